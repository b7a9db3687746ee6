# ACT -> GNC: measured remaining propellant.
std_msgs/Header header
float64[] propellant_kg      # measured propellant per tank (4 main, then RCS) [kg]
float64 total_kg             # measured total [kg]
float64 sigma_kg             # 1-sigma of the total [kg]

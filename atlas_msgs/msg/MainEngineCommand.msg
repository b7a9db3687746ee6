# GNC -> ACT: main engines, commanded at 4 Hz.
std_msgs/Header header
bool[3] on                   # engine on/off command per engine
float64[3] throttle          # commanded throttle per engine, fraction of full thrust, 0.5..1.0 [-]

# A discrete event: touchdown, depletion, slosh limit, phase change, divert, fault.
std_msgs/Header header       # stamp = sim time of the event (may lie inside a step)
string source                # module that raised it
string kind                  # e.g. touchdown, propellant_depleted, slosh_limit, mode, divert, fault
string detail_json           # event details as a JSON object (units in the key names)

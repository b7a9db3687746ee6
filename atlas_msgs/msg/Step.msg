# Master -> modules: execute the instant t_ns. Published on /atlas/lockstep/step.
std_msgs/Header header       # stamp = sim time of the instant
int64 t_ns                   # sim time of the instant [ns]
uint64 index                 # stop index, 0 for the first instant [-]
StepItem[] items             # the modules due at this instant, with their due input counts
bool shutdown                # true: the run is over, close and exit (no step)
string reason                # why the run ends (with shutdown)

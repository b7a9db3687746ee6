# Module -> master: the step of instant t_ns is complete and its outputs are published.
# Published on /atlas/lockstep/done.
std_msgs/Header header       # stamp = sim time of the instant
string module                # module name
uint64 index                 # stop index being acknowledged [-]
int64 t_ns                   # sim time of the instant [ns]
int64 compute_ns             # wall time the module spent in its step [ns] (not part of the digest)
string[] output_topics       # every topic this module publishes
uint64[] published_counts    # cumulative number of messages published on each, after this step [-]
bool terminate               # true: a terminal event ends the run after this instant
string outcome               # with terminate: landed | crashed | tipped | propellant_depleted | slosh_limit | ...
string error                 # non-empty: the module failed in this step (the run aborts)

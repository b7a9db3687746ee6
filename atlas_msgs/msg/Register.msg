# Module -> master, repeated every 0.2 s until the first Step arrives (handshake).
# Published on /atlas/lockstep/register.
string module                # module name from the scenario, e.g. "gnc"
string protocol              # lockstep protocol version, "atlas-lockstep/1"
int32 pid                    # OS process id [-]
string[] pub_topics          # topics the module publishes
string[] pub_types           # their types, e.g. "atlas_msgs/msg/TruthState"
string[] pub_type_hashes     # RIHS01 type hashes of those types
string[] sub_topics          # topics the module subscribes to
string[] sub_types
string[] sub_type_hashes

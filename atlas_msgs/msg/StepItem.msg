# One module's share of a lockstep step: how many messages of each input topic
# it must have received (cumulative since the start of the run) before it steps.
string module                # module name, e.g. "gnc"
string[] due_outputs         # output topics the module must publish at this instant (one message each)
string[] input_topics        # absolute topic names
uint64[] input_counts        # cumulative count due on each input topic at this step [-]

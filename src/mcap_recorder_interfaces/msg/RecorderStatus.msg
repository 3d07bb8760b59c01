# The recorder's state (/bag_recorder/status, reliable, transient local, depth 1),
# published on every change of state (not per message).
uint8 IDLE=0
uint8 RECORDING=1
uint8 state
string path                     # the bag being written ("" when idle)
uint64 message_count            # messages written into it so far (at the change)
string text                     # the last error or event, in words ("" if none)

# The controller's phase (/swingup/controller/phase, reliable, transient local, depth 1):
# published on every phase change, so a late subscriber learns the current phase.
# Phase values are GripperCommand's constants (IDLE ... ABORTED, PROBE).
builtin_interfaces/Time stamp   # sim time of the state that caused the change
uint32 episode                  # simulator episode of the regrasp (0 when idle)
uint8 phase                     # GripperCommand.IDLE ... GripperCommand.PROBE
RegraspOutcome outcome          # set on DONE and ABORTED; SUCCESS/NONE otherwise

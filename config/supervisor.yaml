# The supervisor node (/swingup/regrasp service and action). Units in each comment.
# SupervisorConfig() reads its defaults from this file (share/swingup_supervisor/config).
# Under /** (not a node-named section) so that a command-line -p wins: only the
# supervisor loads this file.
# The controller defaults (gain, impact, tolerance, timeout) and the pitch-selection
# parameters come from controller.yaml, the bar from bar.yaml: the same files the
# controller reads, so the supervisor validates against what the controller will do.
/**:
  ros__parameters:
    use_sim_time: false           # the supervisor reasons on message stamps (sim time)
    record_episodes: true         # one bag per regrasp through bag_recorder
    bag_dir: bags                 # directory of the episode bags (relative to the cwd)
    first_bag_path: ""            # exact path of the first episode's bag (scripts/demo --bag)
    service_wait_wall_s: 10.0     # s (wall): how long to wait for reset/arm/cancel services
    stall_wall_s: 5.0             # s (wall): no new state or command this long = stalled
    settle_margin_s: 1.0          # s (sim): slack beyond timeout + settle before aborting
    bag_tail_wall_s: 0.05         # s (wall): no new step this long after the end -> close bag
    bag_tail_max_wall_s: 2.0      # s (wall): close the episode bag after this at the latest
    feedback_every: 10            # control steps between action feedback messages

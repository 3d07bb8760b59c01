# The supervisor node (/swingup/regrasp service and action). Units in each comment.
# SupervisorConfig() reads its defaults from this file (share/swingup_supervisor/config).
# Under /** (not a node-named section) so that a command-line -p wins: only the
# supervisor loads this file.
# The supervisor holds no controller, bar or simulator parameters: before each regrasp it
# reads the live ones from /controller and /simulator, so it plans with what they will do.
/**:
  ros__parameters:
    use_sim_time: false           # the supervisor reasons on message stamps (sim time)
    record_episodes: true         # one bag per regrasp through bag_recorder
    bag_dir: bags                 # directory of the episode bags (relative to the cwd)
    first_bag_path: ""            # exact path of the first episode's bag (scripts/demo --bag)
    service_wait_wall_s: 10.0     # s (wall): how long to wait for a service or the controller's action
    stall_wall_s: 5.0             # s (wall): no answer from the simulator or the controller this long = lost

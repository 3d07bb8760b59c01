# The bag_recorder node (mcap_recorder). The one home of its defaults: the node reads this
# file (installed as share/mcap_recorder/config/recorder.yaml) for every default, so
# 'ros2 run mcap_recorder bag_recorder' without parameter files behaves as with it.
# Under /** so that a command-line -p wins; only the recorder loads this file.
/**:
  ros__parameters:
    use_sim_time: true            # log times are sim time (/clock)
    record_on_start: false        # idle until /bag_recorder/start (the supervisor's episodes)
    bag_root: bags                # directory for automatically named bags
    compression: zstd             # chunk compression: zstd (this project's choice), lz4 or
    chunk_crc: true               # none; none + chunk_crc false is rosbag2's default
    chunk_size: 786432            # bytes: rosbag2's chunk size (768 KiB)
    discovery_period: 0.5         # s (wall): how often new topics are looked for
    max_chunk_interval: 1.0       # s (wall): longest time a chunk stays open (crash safety)
    queue_depth: 10000            # messages per topic DDS holds for the recorder: 10 s at 1 kHz,
                                  # so a recorder starved by a loaded machine catches up later
    max_queue: 200000             # messages waiting for the writer thread before new ones drop
    batch_period: 0.01            # s (wall): take the queued messages this often, not one
                                  # wake-up per message (0 = wake for each message)
    executor: events              # rclpy's EventsExecutor (events) or SingleThreadedExecutor
    nice: 0                       # niceness added at start-up (0..19); 5 measured slower here
    idle_buffer: 5.0              # s (wall): what an idle recorder keeps of what it received,
                                  # for a bag whose start_time (publish-time floor) is past
    liveliness_lease: 1.0         # s: a client of /bag_recorder/status sees a dead recorder
                                  # within this (automatic liveliness of the status publisher)
    exclude_regex: ""             # topics not recorded (full match); "" = none
    include_hidden_topics: false  # topics with a name token starting with _

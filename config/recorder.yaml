# The bag_recorder node. In the graph the supervisor opens one bag per regrasp (it sets
# bag_path); record_on_start: false keeps the recorder idle until then.
# Under /** so that a command-line -p wins; only the recorder loads this file.
/**:
  ros__parameters:
    use_sim_time: true            # log times are sim time (/clock)
    record_on_start: false        # wait for the supervisor's first episode
    bag_root: bags                # directory for automatically named bags
    compression: zstd             # chunk compression: zstd, lz4 or none
    discovery_period: 0.5         # s (wall): how often new topics are looked for
    max_chunk_interval: 1.0       # s (wall): longest time a chunk stays open (crash safety)
    queue_depth: 10000            # messages per topic DDS holds for the recorder: 10 s at 1 kHz,
                                  # so a recorder starved by a loaded machine catches up later
    batch_period: 0.01            # s (wall): take the queued messages this often, not one
                                  # wake-up per message (0 = wake for each message)
    nice: 0                       # niceness added at start-up (0..19); 5 measured slower here

# The AF mirror graph's default live configuration (af up, af graph): a ROS 2 parameter file.
# Every node gets this file with --ros-args --params-file; 'af up' adds a generated file per node after it
# (viewpoint_deg per detector, the model, the bag directory, ...). Node names: sim_node, camera_<k>,
# detector_<k> (k like 0, 30, m90, 180), af_transformer, af_predictor, af_recorder; wildcards /** and /*.

launcher:  # the launcher's own settings (no node has this name; ROS ignores it)
  ros__parameters:
    observers: all          # 'all' or a list of viewpoints in degrees, like [0, 90, 180]
    source: sim             # sim: ground truth through each observer's frame; depth: cameras and colour blobs; both: one of each
    on_node_exit: restart   # restart a node that dies or hangs (at most max_restarts times), or stop the graph
    max_restarts: 3
    grace_s: 5.0            # SIGINT, then SIGTERM, then SIGKILL, each after this many seconds
    ready_timeout_s: 120.0  # give up when no further subscription came up for this long (a hung node)
    heartbeat_timeout_s: 30.0  # a node silent for this long is hung: killed, then restarted or the graph stopped; 0: off
    random_seed: true       # draw the sim's seed at start-up (a new random sequence of trials every time)
    trials: 0               # trials per action and object, then stop the graph; 0: run until Ctrl-C
    log_dir: out/up         # logs/<node>.log and params/<node>.yaml
    foxglove: 0             # serve the graph to the Foxglove app on this WebSocket port (af up --foxglove); 0: off
    foxglove_host: 127.0.0.1  # the address it binds: this machine only; any other is your choice (--foxglove-host)
    compose: observer       # observer: each observer's camera and detectors in one process; none: one per node
    namespace: /            # every node's namespace (-r __ns:=, af up --namespace); its own topics move to NS/af/...
    # remap: ['/tf:=tf']    # remapping rules '[NODE:]FROM:=TO' for every node (af up -r), as ros2 run's -r

sim_node:
  ros__parameters:
    study: multi            # all five actions of the multi-object study, with each of its three objects
    # actions: [push, bring_left]   # a subset of the study's actions (default: all of them); objects likewise
    trials_per_combination: 1000
    shuffle: true           # a random sequence of actions and objects, not 1000 pushes first
    realtime_factor: 1.0    # free run at real time
    start_delay: 2.0
    on_done: idle

/**:
  ros__parameters:
    study: multi            # the object set of the cameras and detectors (sim_node has its own above)
    setting: fixed          # the sim's object positions and, with study, the observers' pivot

rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 39
  files:
  - duration:
      nanoseconds: 39
    message_count: 40
    path: box_small_test.mcap
    starting_time:
      nanoseconds_since_epoch: 1000000000
  message_count: 40
  relative_file_paths:
  - box_small_test.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1000000000
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 40
    topic_metadata:
      name: /mde/transitions
      offered_qos_profiles: []
      serialization_format: cdr
      type: mde_interfaces/msg/Transition
      type_description_hash: 
        RIHS01_74e88091ac090d413eaff04d6752c509448e1b1502d43d1b2aa1e2a08116cf64
  version: 9

rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 576541945420
  files:
  - duration:
      nanoseconds: 576541945420
    message_count: 1200
    path: box_train2.mcap
    starting_time:
      nanoseconds_since_epoch: 1798126223859211519
  message_count: 1200
  relative_file_paths:
  - box_train2.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1798126223859211519
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 1200
    topic_metadata:
      name: /mde/transitions
      offered_qos_profiles: []
      serialization_format: cdr
      type: mde_interfaces/msg/Transition
      type_description_hash: 
        RIHS01_81d6b4f484a868f64bd55ce3e3decd4a37837a66f764d0b29424977030b7c462
  version: 9

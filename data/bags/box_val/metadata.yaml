rosbag2_bagfile_information:
  compression_format: ''
  compression_mode: ''
  custom_data: null
  duration:
    nanoseconds: 56017228279
  files:
  - duration:
      nanoseconds: 56017228279
    message_count: 120
    path: box_val.mcap
    starting_time:
      nanoseconds_since_epoch: 1798124976987358893
  message_count: 120
  relative_file_paths:
  - box_val.mcap
  ros_distro: rosbags
  starting_time:
    nanoseconds_since_epoch: 1798124976987358893
  storage_identifier: mcap
  topics_with_message_count:
  - message_count: 120
    topic_metadata:
      name: /mde/transitions
      offered_qos_profiles: []
      serialization_format: cdr
      type: mde_interfaces/msg/Transition
      type_description_hash: 
        RIHS01_81d6b4f484a868f64bd55ce3e3decd4a37837a66f764d0b29424977030b7c462
  version: 9

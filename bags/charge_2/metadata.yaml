rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration:
    nanoseconds: 280000000000
  starting_time:
    nanoseconds_since_epoch: 0
  message_count: 5753
  topics_with_message_count:
  - message_count: 2801
    topic_metadata:
      name: /crane/hoist_cmd
      type: ladle_twin_msgs/msg/HoistCommand
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_a7776fc493ca1ad20b65e92aa78ad89a1d6f75efe292c8df8c80ab1387b872ce
  - message_count: 141
    topic_metadata:
      name: /crane/ladle_angle
      type: ladle_twin_msgs/msg/LadleAngle
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_531c4cbf6e97c2c0c9d52579fe0b8fdadb8a45d051a008f05c7d294befeb88e0
  - message_count: 10
    topic_metadata:
      name: /crane/ladle_id
      type: ladle_twin_msgs/msg/LadleIdentity
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_0874051ce16df19dad82d01ebedfdb4a3cafb2696549d9613e38b684eb2c01a4
  - message_count: 2801
    topic_metadata:
      name: /crane/load_cells
      type: ladle_twin_msgs/msg/LoadCells
      serialization_format: cdr
      offered_qos_profiles: []
      type_description_hash: RIHS01_171c2a5cfc742733c6367a52c1c62335687499e2e66f14a84540d651857e2d32
  compression_format: ''
  compression_mode: ''
  relative_file_paths:
  - charge_2.mcap
  files:
  - path: charge_2.mcap
    starting_time:
      nanoseconds_since_epoch: 0
    duration:
      nanoseconds: 280000000000
    message_count: 5753
  custom_data: null
  ros_distro: jazzy

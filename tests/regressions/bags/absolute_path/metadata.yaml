rosbag2_bagfile_information:
  version: 9
  storage_identifier: mcap
  duration: {nanoseconds: 0}
  starting_time: {nanoseconds_since_epoch: 1}
  message_count: 1
  topics_with_message_count: []
  compression_format: ""
  compression_mode: ""
  relative_file_paths: [/etc/passwd]
  files: []
  custom_data: ~
  ros_distro: jazzy

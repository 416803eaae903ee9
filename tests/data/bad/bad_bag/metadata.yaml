rosbag2_bagfile_information:
  version: [9

"""The recorder node: every topic of a run into one rosbag2 bag (:mod:`.node`)."""

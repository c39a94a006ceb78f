# A point landmark (information source) of the range sensor, in the map frame.

# Identifier used in RangeMeasurement.landmark_ids; unique within one problem.
uint32 id

# Position of the landmark [m] (z is ignored by the planar models).
geometry_msgs/Point position

# Tolerance of one joint: 0 = unspecified (server default), -1 = no limit.
string name
float64 position  # rad or m
float64 velocity  # rad/s or m/s
float64 acceleration  # rad/s^2 or m/s^2

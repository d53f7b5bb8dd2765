# Steering broadcast of the formation pilot (topic /formation/steering).
#
# The pilot is the only broadcaster; every agent receives the same command and
# computes its own feedforward term u_i^F = ddelta_i^* + f^F from it (paper
# eqs (3)-(10)). The message carries the commanded accelerations of the virtual
# structure and the state (orientation, angular velocity) the pilot integrated
# from them, so all agents use one consistent virtual structure.
#
# Units are SI. Frames follow REP-103: every vector below is expressed in the
# inertial frame named by header.frame_id, which is always "world".
# header.stamp is the (simulated, when /use_sim_time is set) time t_k at which
# the command applies; in lockstep mode it equals the stamp of the /clock tick
# and of the measurements it answers.

std_msgs/Header header

# f^F: linear acceleration of the virtual structure, m/s^2, world frame.
geometry_msgs/Vector3 linear_acceleration

# tau^F: angular acceleration of the virtual structure, rad/s^2, world frame
# (unit inertia: an acceleration, not a torque).
geometry_msgs/Vector3 angular_acceleration

# q^F: orientation of the virtual structure relative to world, unit quaternion,
# Hamilton product, scalar last (x, y, z, w) as everywhere in ROS.
geometry_msgs/Quaternion orientation

# omega^F: angular velocity of the virtual structure, rad/s, world frame.
geometry_msgs/Vector3 angular_velocity

cmake_minimum_required(VERSION 3.8)
project(formation_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)

# Keep this list in sync with msgs/src/lib.rs (the Rust serde mirror of these types).
rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/SteeringCommand.msg"
  DEPENDENCIES std_msgs geometry_msgs
)

ament_export_dependencies(rosidl_default_runtime)
ament_package()

cmake_minimum_required(VERSION 3.16)
project(amfea_msgs)

find_package(ament_cmake REQUIRED)
find_package(rosidl_default_generators REQUIRED)
find_package(std_msgs REQUIRED)
find_package(geometry_msgs REQUIRED)
find_package(action_msgs REQUIRED)

rosidl_generate_interfaces(${PROJECT_NAME}
  "msg/GenotypeBatch.msg"
  "msg/FitnessBatch.msg"
  "msg/EvaluatorStatus.msg"
  "msg/BestPolicy.msg"
  "msg/GenerationStats.msg"
  "msg/EpisodeResult.msg"
  "srv/GetAction.srv"
  "action/RunEpisode.action"
  DEPENDENCIES std_msgs geometry_msgs action_msgs
)

# The ROS 2 PyPI wheels export *__rosidl_generator_py targets whose include directories point at the wheel
# builder's Python (/opt/python/...). Replace those with this interpreter's directories. On a native ROS install no
# such path exists and this loop changes nothing.
find_package(Python3 REQUIRED COMPONENTS Interpreter Development NumPy)
get_property(_amfea_targets DIRECTORY PROPERTY IMPORTED_TARGETS)
foreach(_target IN LISTS _amfea_targets)
  get_target_property(_dirs ${_target} INTERFACE_INCLUDE_DIRECTORIES)
  if(_dirs AND "${_dirs}" MATCHES "/opt/python/")
    set(_fixed "")
    foreach(_dir IN LISTS _dirs)
      if(_dir MATCHES "^/opt/python/.*numpy")
        list(APPEND _fixed ${Python3_NumPy_INCLUDE_DIRS})
      elseif(_dir MATCHES "^/opt/python/")
        list(APPEND _fixed ${Python3_INCLUDE_DIRS})
      else()
        list(APPEND _fixed ${_dir})
      endif()
    endforeach()
    set_target_properties(${_target} PROPERTIES INTERFACE_INCLUDE_DIRECTORIES "${_fixed}")
  endif()
endforeach()

ament_export_dependencies(rosidl_default_runtime)
ament_package()

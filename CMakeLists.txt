cmake_minimum_required(VERSION 3.10)
project(dmp_recognition)

find_package(catkin REQUIRED COMPONENTS
  message_generation
  std_msgs
  geometry_msgs
  sensor_msgs
  std_srvs
)

catkin_python_setup()

file(GLOB _msg_files RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}/msg ${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg)
file(GLOB _srv_files RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}/srv ${CMAKE_CURRENT_SOURCE_DIR}/srv/*.srv)
if(_msg_files)
  add_message_files(FILES ${_msg_files})
endif()
if(_srv_files)
  add_service_files(FILES ${_srv_files})
endif()
generate_messages(DEPENDENCIES std_msgs geometry_msgs sensor_msgs)

catkin_package(CATKIN_DEPENDS message_runtime std_msgs geometry_msgs sensor_msgs std_srvs)

file(GLOB _scripts ${CMAKE_CURRENT_SOURCE_DIR}/scripts/*)
catkin_install_python(PROGRAMS ${_scripts} DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})

install(DIRECTORY launch config lcmtypes DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION})

if(CATKIN_ENABLE_TESTING)
  find_package(rostest REQUIRED)
  file(GLOB _rostests ${CMAKE_CURRENT_SOURCE_DIR}/test/rostest/*.test)
  foreach(_t ${_rostests})
    add_rostest(${_t})
  endforeach()
endif()

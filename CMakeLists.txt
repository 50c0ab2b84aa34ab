cmake_minimum_required(VERSION 3.12)
project(dmp_recognition)

find_package(catkin REQUIRED COMPONENTS
  message_generation
  std_msgs
  geometry_msgs
  sensor_msgs
  std_srvs
  dynamic_reconfigure
)

catkin_python_setup()

file(GLOB _msg_files CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}/msg ${CMAKE_CURRENT_SOURCE_DIR}/msg/*.msg)
file(GLOB _srv_files CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR}/srv ${CMAKE_CURRENT_SOURCE_DIR}/srv/*.srv)
if(_msg_files)
  add_message_files(FILES ${_msg_files})
endif()
if(_srv_files)
  add_service_files(FILES ${_srv_files})
endif()
generate_messages(DEPENDENCIES std_msgs geometry_msgs sensor_msgs)

# dynamic_reconfigure: cfg/*.cfg -> dmp_recognition.cfg.<Name>Config (Python) in devel and install space
file(GLOB _cfg_files CONFIGURE_DEPENDS RELATIVE ${CMAKE_CURRENT_SOURCE_DIR} ${CMAKE_CURRENT_SOURCE_DIR}/cfg/*.cfg)
if(_cfg_files)
  generate_dynamic_reconfigure_options(${_cfg_files})
endif()

catkin_package(CATKIN_DEPENDS message_runtime std_msgs geometry_msgs sensor_msgs std_srvs dynamic_reconfigure)

# Every file in scripts/ is a node or command line (shebang rewritten to the build's Python at install).
file(GLOB _scripts LIST_DIRECTORIES false CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/scripts/*)
# roslaunch node types that live in the Python package: the command-line runner and the remote env-loader.
set(_node_modules
  ${CMAKE_CURRENT_SOURCE_DIR}/src/dmp_recognition/ros/bridge_run.py
  ${CMAKE_CURRENT_SOURCE_DIR}/src/dmp_recognition/ros/bridge_env_loader.py)
catkin_install_python(PROGRAMS ${_scripts} ${_node_modules} DESTINATION ${CATKIN_PACKAGE_BIN_DESTINATION})
# catkin rewrites only "#!/usr/bin/env python" shebangs; ours say python3, which on PATH may be an interpreter
# without rospy or the pinned requirements. Installed copies start the Python the workspace was built with.
set(_installed_programs ${_scripts} ${_node_modules})
install(CODE "
  foreach(_f ${_installed_programs})
    get_filename_component(_n \${_f} NAME)
    set(_dst \$ENV{DESTDIR}\${CMAKE_INSTALL_PREFIX}/${CATKIN_PACKAGE_BIN_DESTINATION}/\${_n})
    file(READ \${_dst} _text)
    string(REGEX REPLACE \"^#![^\\n]*python3?[^\\n]*\\n\" \"#!${PYTHON_EXECUTABLE}\\n\" _text \"\${_text}\")
    file(WRITE \${_dst} \"\${_text}\")
  endforeach()
")
# the env-loader also at its source-tree path, which the launch files name (<machine env-loader=...>)
catkin_install_python(PROGRAMS ${CMAKE_CURRENT_SOURCE_DIR}/src/dmp_recognition/ros/bridge_env_loader.py
  DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}/src/dmp_recognition/ros)

# Share files: launch files, default configuration, LCM type definitions, the cfg sources and the default
# behaviour libraries (models/); msg/ and srv/ are installed by generate_messages. test/ is not installed.
# Real paths: a workspace may link the folders (tools/bootstrap.sh does), and a link would be installed as a link.
foreach(_dir launch config lcmtypes cfg models)
  get_filename_component(_real ${CMAKE_CURRENT_SOURCE_DIR}/${_dir} REALPATH)
  install(DIRECTORY ${_real}/ DESTINATION ${CATKIN_PACKAGE_SHARE_DESTINATION}/${_dir})
endforeach()

if(CATKIN_ENABLE_TESTING)
  find_package(rostest REQUIRED)
  file(GLOB _rostests ${CMAKE_CURRENT_SOURCE_DIR}/test/rostest/*.test)
  foreach(_t ${_rostests})
    add_rostest(${_t})
  endforeach()
endif()

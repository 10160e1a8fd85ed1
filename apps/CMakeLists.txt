# Configuration code (JSON <-> StudyConfig) as a library so tests can link it.
add_library(stalk_config ${CMAKE_CURRENT_SOURCE_DIR}/config.cpp ${CMAKE_CURRENT_SOURCE_DIR}/config_fields.cpp)
target_link_libraries(stalk_config PUBLIC stalk_calib stalk_core nlohmann_json::nlohmann_json)

# Every other apps/*.cpp belongs to the command-line program.
file(GLOB APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/*.cpp)
list(REMOVE_ITEM APP_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/config.cpp ${CMAKE_CURRENT_SOURCE_DIR}/config_fields.cpp)
add_executable(stalk ${APP_SOURCES})
target_link_libraries(stalk PRIVATE stalk_config stalk_uq stalk_calib stalk_core CLI11::CLI11 nlohmann_json::nlohmann_json)

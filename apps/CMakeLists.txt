add_executable(lucent main.cc)
target_link_libraries(lucent PRIVATE lucent_graph lucent_synth CLI11::CLI11)

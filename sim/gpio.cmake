# The simulated GPIO chip and its test backdoor join mt::sim.
target_sources(mt_sim PRIVATE
  ${CMAKE_CURRENT_LIST_DIR}/src/sim_gpio.cpp
  ${CMAKE_CURRENT_LIST_DIR}/src/sim_gpio_backdoor.cpp)

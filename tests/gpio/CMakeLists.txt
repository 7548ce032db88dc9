# hal::Gpio conformance (sim chip always, libgpiod on a gpio-sim chip) and the libgpiod back
# end's own errors: unit. The simulated chip's backdoor and threading: sim.
mt_add_gtest(gpio_test
  SOURCES gpio_conformance_test.cpp gpio_harness.cpp gpiod_gpio_test.cpp
  LIBS mt::sim mt::hal_gpiod
  LABELS unit)
mt_add_gtest(gpio_sim_test
  SOURCES sim_gpio_test.cpp
  LIBS mt::sim
  LABELS sim)

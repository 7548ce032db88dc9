# mt::outputs: the Live Link Face packet against a parser written from its description, and the
# senders over real UDP sockets on 127.0.0.1 (OSC decoded by a liblo server).
mt_add_gtest(outputs_test
  SOURCES outputs_test.cpp osc_test.cpp
  LIBS mt::outputs mt::runtime PkgConfig::LIBLO
  LABELS unit)

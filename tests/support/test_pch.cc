// The object the test precompiled header is built with (tests/CMakeLists.txt).

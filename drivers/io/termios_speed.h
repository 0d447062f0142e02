// The termios speed constant of a baud rate: the serial source's pty path and the NMEA output's
// serial/pty targets set their line with it.
#pragma once

#include <termios.h>

namespace canyon {

// B0 for a rate termios has no constant for (1200 ... 921600 are known).
inline speed_t termios_speed(int baud) {
  switch (baud) {
    case 1200:
      return B1200;
    case 2400:
      return B2400;
    case 4800:
      return B4800;
    case 9600:
      return B9600;
    case 19200:
      return B19200;
    case 38400:
      return B38400;
    case 57600:
      return B57600;
    case 115200:
      return B115200;
    case 230400:
      return B230400;
    case 460800:
      return B460800;
    case 921600:
      return B921600;
    default:
      return B0;
  }
}

}  // namespace canyon

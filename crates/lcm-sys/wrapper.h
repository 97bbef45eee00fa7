/* The part of liblcm that lcm-sys exposes: the core API and the event log API. */
#include <lcm/lcm.h>
#include <lcm/eventlog.h>

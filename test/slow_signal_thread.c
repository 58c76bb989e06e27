/* LD_PRELOAD shim for test_shutdown.py: rclpy's signal thread, after it triggers a guard
 * condition (waking the executor the signal stopped), sleeps SLOW_SIGNAL_THREAD_US
 * microseconds before it goes on -- what a thread preempted there on a loaded machine
 * does.  Calls from the main thread are not delayed. */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <stdlib.h>
#include <sys/syscall.h>
#include <unistd.h>

typedef int (*trigger_fn)(void *);

int rcl_trigger_guard_condition(void *guard_condition)
{
  static trigger_fn real = NULL;
  if (real == NULL) {
    /* rcl is loaded RTLD_LOCAL (a Python extension's dependency): RTLD_NEXT misses it */
    void *rcl = dlopen("librcl.so", RTLD_NOW | RTLD_NOLOAD);
    real = rcl ? (trigger_fn)dlsym(rcl, "rcl_trigger_guard_condition") : NULL;
    if (real == NULL) {
      static const char message[] = "slow_signal_thread: librcl not found\n";
      write(2, message, sizeof message - 1);
      _exit(99);
    }
  }
  int ret = real(guard_condition);
  const char *delay = getenv("SLOW_SIGNAL_THREAD_US");
  if (delay != NULL && syscall(SYS_gettid) != getpid()) {
    usleep((useconds_t)atoi(delay));
  }
  return ret;
}

/* mtfault: an ALSA capture PCM (external I/O plugin, alsa-lib's ioplug API) that behaves like a
 * sound card and fails on command, so that AlsaSource's recovery paths run through the real
 * alsa-lib. Test code only.
 *
 * Configuration:
 *   pcm_type.mtfault { lib "/abs/path/libasound_module_pcm_mtfault.so" }
 *   pcm.mic { type mtfault control "/abs/dir" }
 *
 * The device. Capture only, interleaved S16_LE, 1 or 2 channels, 8000 ... 192000 Hz. The
 * hardware pointer advances with CLOCK_MONOTONIC from snd_pcm_start() on, like a DMA engine
 * writing a ring of buffer_size frames; poll() wakes once a period (a timerfd). When the ring
 * fills (avail reaches buffer_size) the stream overruns, as a kernel driver's does at
 * stop_threshold. Every channel of a frame carries the same sample: the frame's capture time,
 * counted in frames since the PCM was opened, modulo 65536, as a signed 16-bit value, so a test
 * can tell from the samples alone how much sound was lost.
 *
 * The control folder, looked at whenever alsa-lib asks for the pointer or the poll events:
 *   xrun      (created by the test, removed by the plugin) overrun now.
 *   suspend   (removed by the plugin) suspend now, as at system sleep; the file holds N: the
 *             next N resume callbacks answer -EAGAIN, the one after resumes. (alsa-lib's ioplug
 *             drops the callback's result, so snd_pcm_resume() returns 0 regardless; a resume
 *             that did not happen shows as a PCM still SUSPENDED.)
 *   gone      (left in place) the device is unplugged while the file exists: opening, prepare,
 *             start and resume fail with -ENODEV. Holding "pointer", the pointer callback fails
 *             (ioplug turns that into an xrun); otherwise the PCM goes DISCONNECTED, as a kernel
 *             PCM does.
 *   log       (written by the plugin) one line per event: "<CLOCK_MONOTONIC ns> <event> <n>",
 *             events open, open-failed, prepare, start, overrun, xrun, suspend, resume-eagain,
 *             resume, gone, close.
 */
#include <alsa/asoundlib.h>
#include <alsa/pcm_external.h>
#include <errno.h>
#include <fcntl.h>
#include <inttypes.h>
#include <poll.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/timerfd.h>
#include <time.h>
#include <unistd.h>

typedef struct {
  snd_pcm_ioplug_t io;
  char control[512];
  int timer_fd;
  int16_t* ring; /* buffer_size frames × channels: what the "DMA" wrote */
  snd_pcm_uframes_t avail_min;
  int running;       /* the hardware clock runs (between start and xrun/suspend/stop) */
  int error_wakeup;  /* the timer is left expired so that poll() reports the error */
  int64_t epoch_ns;  /* open time: the samples count frames from here */
  int64_t origin_ns; /* time at which hw frame origin_frame entered the ring */
  uint64_t origin_frame;
  uint64_t origin_stamp;  /* the sample value (frames since epoch_ns) of hw frame origin_frame */
  uint64_t hw;            /* frames written to the ring since prepare */
  int resume_eagain_left; /* resume callbacks that will still answer -EAGAIN */
} mtfault_t;

static int64_t now_ns(void) {
  struct timespec ts;
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return (int64_t)ts.tv_sec * 1000000000 + ts.tv_nsec;
}

static void control_path(const mtfault_t* f, const char* name, char* out, size_t size) {
  snprintf(out, size, "%s/%s", f->control, name);
}

static void log_event(const char* control, const char* event, long long n) {
  char path[600];
  snprintf(path, sizeof path, "%s/log", control);
  int fd = open(path, O_WRONLY | O_APPEND | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) return;
  char line[128];
  int len = snprintf(line, sizeof line, "%" PRId64 " %s %lld\n", now_ns(), event, n);
  if (len > 0 && write(fd, line, (size_t)len) < 0) { /* a test will notice the missing line */
  }
  close(fd);
}

/* Reads a small control file: 0 and its first word in `text`, or -1 when it does not exist. */
static int read_control(const char* control, const char* name, char* text, size_t size) {
  char path[600];
  snprintf(path, sizeof path, "%s/%s", control, name);
  int fd = open(path, O_RDONLY | O_CLOEXEC);
  if (fd < 0) return -1;
  ssize_t n = read(fd, text, size - 1);
  close(fd);
  text[n > 0 ? n : 0] = '\0';
  text[strcspn(text, " \t\r\n")] = '\0';
  return 0;
}

/* A one-shot command: present → removed and acted upon exactly once. */
static int take_control(const mtfault_t* f, const char* name, char* text, size_t size) {
  if (read_control(f->control, name, text, size) != 0) return 0;
  char path[600];
  control_path(f, name, path, sizeof path);
  return unlink(path) == 0;
}

static void arm_timer(mtfault_t* f, int64_t first_ns, int64_t interval_ns) {
  struct itimerspec its;
  memset(&its, 0, sizeof its);
  its.it_value.tv_sec = first_ns / 1000000000;
  its.it_value.tv_nsec = first_ns % 1000000000;
  its.it_interval.tv_sec = interval_ns / 1000000000;
  its.it_interval.tv_nsec = interval_ns % 1000000000;
  timerfd_settime(f->timer_fd, 0, &its, NULL);
}

static int64_t period_ns(const mtfault_t* f) {
  return (int64_t)f->io.period_size * 1000000000 / (int64_t)f->io.rate;
}

/* Entering XRUN, SUSPENDED or DISCONNECTED: like a kernel PCM, poll() reports at once (the
 * timerfd is left expired, so it stays readable until prepare or resume re-arm it). */
static void enter_error_state(mtfault_t* f, snd_pcm_state_t state) {
  f->running = 0;
  f->error_wakeup = 1;
  /* ioplug sets XRUN itself when pointer() fails, but not when this is reached from
   * poll_revents(), whose caller then looks at the state to pick its error. */
  snd_pcm_ioplug_set_state(&f->io, state);
  arm_timer(f, 1, 0);
}

/* Writes the frames the hardware has captured by `now`; -EPIPE when the ring overran. */
static int advance(mtfault_t* f, int64_t now) {
  if (!f->running || !f->ring) return 0;
  const uint64_t target =
      f->origin_frame + (uint64_t)((now - f->origin_ns) * (int64_t)f->io.rate / 1000000000);
  const uint64_t appl = f->io.appl_ptr; /* reset to 0 at prepare, as hw is */
  const unsigned channels = f->io.channels;
  while (f->hw < target) {
    const int16_t s = (int16_t)(uint16_t)((f->origin_stamp + (f->hw - f->origin_frame)) & 0xffff);
    int16_t* frame = f->ring + (f->hw % f->io.buffer_size) * channels;
    for (unsigned c = 0; c < channels; ++c) frame[c] = s;
    ++f->hw;
    /* Full ring: avail reached the stop threshold (buffer_size). Stopping here also keeps avail
     * below buffer_size while running, so ioplug's wrap-around arithmetic on the pointer (modulo
     * buffer_size) is never ambiguous. */
    if (f->hw - appl >= f->io.buffer_size) {
      log_event(f->control, "overrun", (long long)f->hw);
      enter_error_state(f, SND_PCM_STATE_XRUN);
      return -EPIPE;
    }
  }
  return 0;
}

/* Applies the control folder. Returns a negative errno for pointer() to return. */
static int check_control(mtfault_t* f) {
  char text[64];
  if (read_control(f->control, "gone", text, sizeof text) == 0) {
    const snd_pcm_state_t st = f->io.state;
    if (st != SND_PCM_STATE_DISCONNECTED && st != SND_PCM_STATE_XRUN) {
      log_event(f->control, "gone", 0);
      if (strcmp(text, "pointer") == 0) {
        enter_error_state(f, SND_PCM_STATE_XRUN);
        return -ENODEV;
      }
      enter_error_state(f, SND_PCM_STATE_DISCONNECTED);
    }
    return strcmp(text, "pointer") == 0 ? -ENODEV : 0;
  }
  if (f->io.state != SND_PCM_STATE_RUNNING) return 0;
  if (take_control(f, "xrun", text, sizeof text)) {
    if (advance(f, now_ns()) < 0) return -EPIPE;
    log_event(f->control, "xrun", (long long)f->hw);
    enter_error_state(f, SND_PCM_STATE_XRUN);
    return -EPIPE;
  }
  if (take_control(f, "suspend", text, sizeof text)) {
    if (advance(f, now_ns()) < 0) return -EPIPE;
    f->resume_eagain_left = atoi(text);
    log_event(f->control, "suspend", f->resume_eagain_left);
    enter_error_state(f, SND_PCM_STATE_SUSPENDED);
  }
  return 0;
}

static int gone(const mtfault_t* f) {
  char text[64];
  return read_control(f->control, "gone", text, sizeof text) == 0;
}

static snd_pcm_sframes_t mtfault_pointer(snd_pcm_ioplug_t* io) {
  mtfault_t* f = io->private_data;
  int err = check_control(f);
  if (err < 0) return err;
  if (advance(f, now_ns()) < 0) return -EPIPE;
  return (snd_pcm_sframes_t)(f->hw % io->buffer_size);
}

static snd_pcm_sframes_t mtfault_transfer(snd_pcm_ioplug_t* io, const snd_pcm_channel_area_t* areas,
                                          snd_pcm_uframes_t offset, snd_pcm_uframes_t size) {
  mtfault_t* f = io->private_data;
  for (snd_pcm_uframes_t i = 0; i < size; ++i) {
    const int16_t* frame = f->ring + ((io->appl_ptr + i) % io->buffer_size) * io->channels;
    for (unsigned c = 0; c < io->channels; ++c) {
      char* dst = (char*)areas[c].addr + (areas[c].first + areas[c].step * (offset + i)) / 8;
      memcpy(dst, &frame[c], sizeof frame[c]);
    }
  }
  return (snd_pcm_sframes_t)size;
}

static int mtfault_hw_params(snd_pcm_ioplug_t* io, snd_pcm_hw_params_t* params) {
  (void)params;
  mtfault_t* f = io->private_data;
  free(f->ring);
  f->ring = calloc(io->buffer_size * io->channels, sizeof *f->ring);
  return f->ring ? 0 : -ENOMEM;
}

static int mtfault_sw_params(snd_pcm_ioplug_t* io, snd_pcm_sw_params_t* params) {
  mtfault_t* f = io->private_data;
  snd_pcm_sw_params_get_avail_min(params, &f->avail_min);
  return 0;
}

static int mtfault_prepare(snd_pcm_ioplug_t* io) {
  mtfault_t* f = io->private_data;
  if (gone(f)) return -ENODEV;
  f->running = 0;
  f->error_wakeup = 0;
  f->hw = 0;
  f->resume_eagain_left = 0;
  arm_timer(f, 0, 0);
  log_event(f->control, "prepare", 0);
  return 0;
}

static void start_clock(mtfault_t* f) {
  f->running = 1;
  f->error_wakeup = 0;
  f->origin_ns = now_ns();
  f->origin_frame = f->hw;
  f->origin_stamp = (uint64_t)((f->origin_ns - f->epoch_ns) * (int64_t)f->io.rate / 1000000000);
  arm_timer(f, period_ns(f), period_ns(f));
}

static int mtfault_start(snd_pcm_ioplug_t* io) {
  mtfault_t* f = io->private_data;
  if (gone(f)) return -ENODEV;
  start_clock(f);
  log_event(f->control, "start", 0);
  return 0;
}

static int mtfault_stop(snd_pcm_ioplug_t* io) {
  mtfault_t* f = io->private_data;
  f->running = 0;
  arm_timer(f, 0, 0);
  return 0;
}

static int mtfault_resume(snd_pcm_ioplug_t* io) {
  mtfault_t* f = io->private_data;
  if (io->state != SND_PCM_STATE_SUSPENDED) return 0;
  if (gone(f)) return -ENODEV;
  if (f->resume_eagain_left > 0) {
    log_event(f->control, "resume-eagain", f->resume_eagain_left--);
    return -EAGAIN;
  }
  /* The ring keeps what it held; capture goes on from now (the suspended stretch is lost). */
  start_clock(f);
  snd_pcm_ioplug_set_state(io, SND_PCM_STATE_RUNNING);
  log_event(f->control, "resume", (long long)f->hw);
  return 0;
}

static int mtfault_poll_revents(snd_pcm_ioplug_t* io, struct pollfd* pfd, unsigned int nfds,
                                unsigned short* revents) {
  mtfault_t* f = io->private_data;
  (void)pfd;
  (void)nfds;
  uint64_t expirations;
  if (!f->error_wakeup && read(f->timer_fd, &expirations, sizeof expirations) < 0) {
    /* not expired yet (EAGAIN): nothing to drain */
  }
  check_control(f);
  advance(f, now_ns());
  const snd_pcm_state_t st = io->state;
  if (st == SND_PCM_STATE_XRUN || st == SND_PCM_STATE_SUSPENDED ||
      st == SND_PCM_STATE_DISCONNECTED || f->error_wakeup) {
    *revents = POLLERR;
  } else if (st == SND_PCM_STATE_RUNNING && f->hw - io->appl_ptr >= f->avail_min) {
    *revents = POLLIN;
  } else {
    *revents = 0;
  }
  return 0;
}

static int mtfault_close(snd_pcm_ioplug_t* io) {
  mtfault_t* f = io->private_data;
  log_event(f->control, "close", 0);
  close(f->timer_fd);
  free(f->ring);
  free(f);
  return 0;
}

static const snd_pcm_ioplug_callback_t mtfault_callbacks = {
    .start = mtfault_start,
    .stop = mtfault_stop,
    .pointer = mtfault_pointer,
    .transfer = mtfault_transfer,
    .close = mtfault_close,
    .hw_params = mtfault_hw_params,
    .sw_params = mtfault_sw_params,
    .prepare = mtfault_prepare,
    .resume = mtfault_resume,
    .poll_revents = mtfault_poll_revents,
};

static int set_constraints(snd_pcm_ioplug_t* io) {
  static const unsigned int access[] = {SND_PCM_ACCESS_RW_INTERLEAVED};
  static const unsigned int formats[] = {SND_PCM_FORMAT_S16_LE};
  int err;
  if ((err = snd_pcm_ioplug_set_param_list(io, SND_PCM_IOPLUG_HW_ACCESS, 1, access)) < 0 ||
      (err = snd_pcm_ioplug_set_param_list(io, SND_PCM_IOPLUG_HW_FORMAT, 1, formats)) < 0 ||
      (err = snd_pcm_ioplug_set_param_minmax(io, SND_PCM_IOPLUG_HW_CHANNELS, 1, 2)) < 0 ||
      (err = snd_pcm_ioplug_set_param_minmax(io, SND_PCM_IOPLUG_HW_RATE, 8000, 192000)) < 0 ||
      (err = snd_pcm_ioplug_set_param_minmax(io, SND_PCM_IOPLUG_HW_PERIOD_BYTES, 32, 1 << 20)) <
          0 ||
      (err = snd_pcm_ioplug_set_param_minmax(io, SND_PCM_IOPLUG_HW_BUFFER_BYTES, 64, 4 << 20)) <
          0 ||
      (err = snd_pcm_ioplug_set_param_minmax(io, SND_PCM_IOPLUG_HW_PERIODS, 2, 64)) < 0) {
    return err;
  }
  return 0;
}

SND_PCM_PLUGIN_DEFINE_FUNC(mtfault) {
  (void)root;
  const char* control = NULL;
  snd_config_iterator_t i, next;
  snd_config_for_each(i, next, conf) {
    snd_config_t* n = snd_config_iterator_entry(i);
    const char* id;
    if (snd_config_get_id(n, &id) < 0) continue;
    if (strcmp(id, "comment") == 0 || strcmp(id, "type") == 0 || strcmp(id, "hint") == 0) continue;
    if (strcmp(id, "control") == 0 && snd_config_get_string(n, &control) == 0) continue;
    SNDERR("mtfault: unknown field %s", id);
    return -EINVAL;
  }
  if (!control || strlen(control) >= sizeof(((mtfault_t*)0)->control)) {
    SNDERR("mtfault: needs a control folder");
    return -EINVAL;
  }
  if (stream != SND_PCM_STREAM_CAPTURE) return -EINVAL;
  char text[64];
  if (read_control(control, "gone", text, sizeof text) == 0) {
    log_event(control, "open-failed", 0);
    return -ENODEV;
  }

  mtfault_t* f = calloc(1, sizeof *f);
  if (!f) return -ENOMEM;
  snprintf(f->control, sizeof f->control, "%s", control);
  f->epoch_ns = now_ns();
  f->avail_min = 1;
  f->timer_fd = timerfd_create(CLOCK_MONOTONIC, TFD_NONBLOCK | TFD_CLOEXEC);
  if (f->timer_fd < 0) {
    int err = -errno;
    free(f);
    return err;
  }
  f->io.version = SND_PCM_IOPLUG_VERSION;
  f->io.name = "meshtalk fault-injecting capture PCM";
  f->io.callback = &mtfault_callbacks;
  f->io.private_data = f;
  f->io.poll_fd = f->timer_fd;
  f->io.poll_events = POLLIN;
  int err = snd_pcm_ioplug_create(&f->io, name, stream, mode);
  if (err < 0) {
    close(f->timer_fd);
    free(f);
    return err;
  }
  if ((err = set_constraints(&f->io)) < 0) {
    snd_pcm_ioplug_delete(&f->io); /* calls mtfault_close */
    return err;
  }
  log_event(control, "open", 0);
  *pcmp = f->io.pcm;
  return 0;
}

SND_PCM_PLUGIN_SYMBOL(mtfault);

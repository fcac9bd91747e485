/* posix_main.c: the reference bridge on a POSIX host, in front of a simulated cart.
 *
 *   cc -std=c99 -Wall -Wextra -Werror -O2 -o cartlab_bridge posix_main.c cartlab_bridge.c -lm
 *   ./cartlab_bridge --pty                                   (prints "pty /dev/pts/N")
 *   ./cartlab_bridge --udp 127.0.0.1:50000 --peer 127.0.0.1:50001
 *
 * The hardware layer (cl_hw) is a simulated single cart: mass, viscous damping, Coulomb and
 * breakaway friction, driven by a zero-order-held force = DAC code × N per code, integrated in
 * fine substeps up to every instant the core reads the encoder or writes the DAC. The clock is
 * CLOCK_MONOTONIC. Fault injection (seeded) sits in the send function. At the end (--duration,
 * SIGINT or SIGTERM) one JSON object with the counters goes to stdout. See README.md.
 */
#if !defined(_POSIX_C_SOURCE) || _POSIX_C_SOURCE < 200809L
#undef _POSIX_C_SOURCE
#define _POSIX_C_SOURCE 200809L
#endif
#ifndef _XOPEN_SOURCE
#define _XOPEN_SOURCE 700 /* posix_openpt, grantpt, unlockpt, ptsname */
#endif

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netinet/in.h>
#include <signal.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/select.h>
#include <sys/socket.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "cartlab_bridge.h"

/* ---- options ---------------------------------------------------------------------------- */

typedef struct {
    int pty;
    const char *udp_bind, *udp_peer;
    uint32_t rate_hz, bridge_id, watchdog_us, dac_bits, error_interval_us;
    double full_scale_v, n_per_volt, force_limit_n;
    double mass_kg, damping, coulomb_n, static_n, counts_per_m, end_stop_m, x0_m, substep_us;
    uint64_t seed;
    double drop, corrupt, garbage, duplicate;
    double disconnect_after_s, mute_after_s, mute_for_s, duration_s, linger_s, start_timeout_s;
    int start_on_rx;
} options;

static void usage(void) {
    fprintf(stderr,
            "usage: cartlab_bridge (--pty | --udp BIND_ADDR:PORT --peer ADDR:PORT) [options]\n"
            "  bridge:  --rate HZ (1000) --bridge-id N (0xCA57) --watchdog-us N (5000) --dac-bits N (16)\n"
            "           --error-interval-us N (10000: least time between two Errors of one code)\n"
            "  cart:    --mass KG (2.77) --damping NS_PER_M (2.0) --coulomb N (0.3) --static N (0.45)\n"
            "           --full-scale-v V (10) --n-per-volt N (5.5) --force-limit N (50)\n"
            "           --counts-per-m C (226628.9) --end-stop M (0.05) --x0 M (0) --substep-us US (10)\n"
            "  faults:  --seed N (1) --drop P --corrupt P --garbage P --duplicate P\n"
            "           --disconnect-after S --mute-after S --mute-for S (Samples latched, not sent)\n"
            "  run:     --duration S --linger S (keep the line open, idle, before exiting)\n"
            "           --start-on-rx (start when the console first sends) --start-timeout S (30)\n");
}

static double num(const char *opt, const char *s) {
    char *end;
    double v;
    if (!s) {
        fprintf(stderr, "cartlab_bridge: %s needs a value\n", opt);
        exit(2);
    }
    errno = 0;
    v = strtod(s, &end);
    if (errno || end == s || *end || !isfinite(v)) {
        fprintf(stderr, "cartlab_bridge: %s: not a number: %s\n", opt, s);
        exit(2);
    }
    return v;
}

static uint32_t u32opt(const char *opt, const char *s) {
    char *end;
    unsigned long long v;
    if (!s) {
        fprintf(stderr, "cartlab_bridge: %s needs a value\n", opt);
        exit(2);
    }
    errno = 0;
    v = strtoull(s, &end, 0);
    if (errno || end == s || *end || v > 0xFFFFFFFFull) {
        fprintf(stderr, "cartlab_bridge: %s: not a 32-bit unsigned integer: %s\n", opt, s);
        exit(2);
    }
    return (uint32_t)v;
}

static double prob(const char *opt, const char *s) {
    double p = num(opt, s);
    if (p < 0 || p > 1) {
        fprintf(stderr, "cartlab_bridge: %s: a probability is 0 to 1, got %s\n", opt, s);
        exit(2);
    }
    return p;
}

static void parse(int argc, char **argv, options *o) {
    int i;
    memset(o, 0, sizeof *o);
    o->rate_hz = 1000;
    o->bridge_id = 0xCA57;
    o->watchdog_us = 5000;
    o->dac_bits = 16;
    o->error_interval_us = 10000;
    o->full_scale_v = 10.0;
    o->n_per_volt = 5.5;
    o->force_limit_n = 50.0;
    o->mass_kg = 2.77; /* 0.77 cart + 2.0 load: case 2 */
    o->damping = 2.0;
    o->coulomb_n = 0.3;
    o->static_n = 0.45;
    o->counts_per_m = 226628.9;
    o->end_stop_m = 0.05;
    o->substep_us = 10.0;
    o->seed = 1;
    o->start_timeout_s = 30.0;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
#define OPT(name) (strcmp(a, name) == 0 && (i++, 1))
        if (strcmp(a, "--pty") == 0) o->pty = 1;
        else if (strcmp(a, "--start-on-rx") == 0) o->start_on_rx = 1;
        else if (strcmp(a, "--help") == 0 || strcmp(a, "-h") == 0) { usage(); exit(0); }
        else if (OPT("--udp")) o->udp_bind = v;
        else if (OPT("--peer")) o->udp_peer = v;
        else if (OPT("--rate")) o->rate_hz = u32opt(a, v);
        else if (OPT("--bridge-id")) o->bridge_id = u32opt(a, v);
        else if (OPT("--watchdog-us")) o->watchdog_us = u32opt(a, v);
        else if (OPT("--dac-bits")) o->dac_bits = u32opt(a, v);
        else if (OPT("--error-interval-us")) o->error_interval_us = u32opt(a, v);
        else if (OPT("--full-scale-v")) o->full_scale_v = num(a, v);
        else if (OPT("--n-per-volt")) o->n_per_volt = num(a, v);
        else if (OPT("--force-limit")) o->force_limit_n = num(a, v);
        else if (OPT("--mass")) o->mass_kg = num(a, v);
        else if (OPT("--damping")) o->damping = num(a, v);
        else if (OPT("--coulomb")) o->coulomb_n = num(a, v);
        else if (OPT("--static")) o->static_n = num(a, v);
        else if (OPT("--counts-per-m")) o->counts_per_m = num(a, v);
        else if (OPT("--end-stop")) o->end_stop_m = num(a, v);
        else if (OPT("--x0")) o->x0_m = num(a, v);
        else if (OPT("--substep-us")) o->substep_us = num(a, v);
        else if (OPT("--seed")) o->seed = (uint64_t)num(a, v);
        else if (OPT("--drop")) o->drop = prob(a, v);
        else if (OPT("--corrupt")) o->corrupt = prob(a, v);
        else if (OPT("--garbage")) o->garbage = prob(a, v);
        else if (OPT("--duplicate")) o->duplicate = prob(a, v);
        else if (OPT("--disconnect-after")) o->disconnect_after_s = num(a, v);
        else if (OPT("--mute-after")) o->mute_after_s = num(a, v);
        else if (OPT("--mute-for")) o->mute_for_s = num(a, v);
        else if (OPT("--duration")) o->duration_s = num(a, v);
        else if (OPT("--linger")) o->linger_s = num(a, v);
        else if (OPT("--start-timeout")) o->start_timeout_s = num(a, v);
        else {
            fprintf(stderr, "cartlab_bridge: unknown option %s\n", a);
            usage();
            exit(2);
        }
#undef OPT
    }
    if (o->pty == (o->udp_bind != NULL) || (o->udp_bind && !o->udp_peer)) {
        fprintf(stderr, "cartlab_bridge: give --pty, or --udp BIND_ADDR:PORT with --peer ADDR:PORT\n");
        usage();
        exit(2);
    }
    if (o->rate_hz < 1 || o->watchdog_us < 1 || o->dac_bits < 2 || o->dac_bits > 32 || o->mass_kg <= 0 ||
        o->counts_per_m <= 0 || o->full_scale_v <= 0 || o->n_per_volt <= 0 || o->force_limit_n <= 0 ||
        o->substep_us <= 0 || o->damping < 0 || o->coulomb_n < 0 || o->static_n < 0 || o->end_stop_m <= 0) {
        fprintf(stderr, "cartlab_bridge: an option is out of range (rates, periods, masses and scales > 0)\n");
        exit(2);
    }
}

/* ---- seeded randomness (SplitMix64) ------------------------------------------------------ */

static uint64_t rng_state;
static uint64_t rng_u64(void) {
    uint64_t z = (rng_state += 0x9E3779B97F4A7C15ull);
    z = (z ^ (z >> 30)) * 0xBF58476D1CE4E5B9ull;
    z = (z ^ (z >> 27)) * 0x94D049BB133111EBull;
    return z ^ (z >> 31);
}
static double rng_unit(void) { return (double)(rng_u64() >> 11) / 9007199254740992.0; }
static int chance(double p) { return p > 0 && rng_unit() < p; }

/* ---- the simulated cart ------------------------------------------------------------------- */

typedef struct {
    double t, x, v, force;
    double max_x, max_x_after_trip;
} cart;

static options opt;
static cart plant;
static double codes_per_volt;

static void cart_step(double dt) {
    const double m = opt.mass_kg, c = opt.damping, fc = opt.coulomb_n, fs = opt.static_n, f = plant.force;
    double v0 = plant.v, v1, a;
    if (v0 == 0.0) {
        if (fabs(f) <= fs) { /* stuck */
            plant.t += dt;
            return;
        }
        a = (f - (f > 0 ? fc : -fc)) / m;
        v1 = a * dt;
    } else {
        a = (f - c * v0 - (v0 > 0 ? fc : -fc)) / m;
        v1 = v0 + a * dt;
        if ((v0 > 0 && v1 < 0) || (v0 < 0 && v1 > 0)) v1 = 0.0; /* friction stops, never reverses */
    }
    plant.x += 0.5 * (v0 + v1) * dt;
    plant.v = v1;
    if (plant.x > opt.end_stop_m) { plant.x = opt.end_stop_m; plant.v = 0; }
    if (plant.x < -opt.end_stop_m) { plant.x = -opt.end_stop_m; plant.v = 0; }
    if (plant.x > plant.max_x) plant.max_x = plant.x;
    if (plant.x > plant.max_x_after_trip) plant.max_x_after_trip = plant.x;
    plant.t += dt;
}

static void cart_advance(double t) {
    double h = opt.substep_us * 1e-6;
    while (plant.t < t) {
        double dt = t - plant.t < h ? t - plant.t : h;
        if (dt < 1e-12) { plant.t = t; break; }
        cart_step(dt);
    }
}

/* ---- clock -------------------------------------------------------------------------------- */

static struct timespec t0;
static uint64_t mono_us(void) {
    struct timespec ts;
    int64_t us;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    us = (int64_t)(ts.tv_sec - t0.tv_sec) * 1000000 + (int64_t)(ts.tv_nsec - t0.tv_nsec) / 1000;
    return us > 0 ? (uint64_t)us : 0u;
}
/* Bridge time: from start-up (the first Hello). */
static uint64_t start_us;
static uint64_t bridge_us(void) { return mono_us() - start_us; }

/* ---- carriage ----------------------------------------------------------------------------- */

static int fd = -1, slave_fd = -1;
static struct sockaddr_in peer;
static uint8_t txq[8192];
static size_t txq_len;

static void tx_flush(void) {
    while (txq_len > 0) {
        ssize_t w = write(fd, txq, txq_len);
        if (w <= 0) return; /* EAGAIN: later */
        memmove(txq, txq + w, txq_len - (size_t)w);
        txq_len -= (size_t)w;
    }
}

/* One frame to the line without waiting: 0 if taken, -1 if dropped. */
static int line_put(const uint8_t *f, size_t n) {
    if (opt.pty) {
        tx_flush();
        if (txq_len + n > sizeof txq) return -1; /* nobody reads: drop the whole frame */
        memcpy(txq + txq_len, f, n);
        txq_len += n;
        tx_flush();
        return 0;
    }
    return sendto(fd, f, n, 0, (const struct sockaddr *)&peer, sizeof peer) == (ssize_t)n ? 0 : -1;
}

static int parse_addr(const char *s, struct sockaddr_in *a) {
    char host[64];
    const char *colon = strrchr(s, ':');
    char *end;
    long port;
    if (!colon || (size_t)(colon - s) >= sizeof host) return -1;
    memcpy(host, s, (size_t)(colon - s));
    host[colon - s] = 0;
    port = strtol(colon + 1, &end, 10);
    if (*end || port < 0 || port > 65535) return -1;
    memset(a, 0, sizeof *a);
    a->sin_family = AF_INET;
    a->sin_port = htons((uint16_t)port);
    return inet_pton(AF_INET, host, &a->sin_addr) == 1 ? 0 : -1;
}

static void set_raw(int f) {
    struct termios t;
    if (tcgetattr(f, &t) != 0) return;
    t.c_iflag &= ~(tcflag_t)(IGNBRK | BRKINT | PARMRK | ISTRIP | INLCR | IGNCR | ICRNL | IXON | IXOFF);
    t.c_oflag &= ~(tcflag_t)OPOST;
    t.c_lflag &= ~(tcflag_t)(ECHO | ECHONL | ICANON | ISIG | IEXTEN);
    t.c_cflag &= ~(tcflag_t)(CSIZE | PARENB | CSTOPB);
    t.c_cflag |= CS8 | CREAD | CLOCAL;
    t.c_cc[VMIN] = 1;
    t.c_cc[VTIME] = 0;
    tcsetattr(f, TCSANOW, &t);
}

static void open_carriage(void) {
    if (opt.pty) {
        const char *name;
        fd = posix_openpt(O_RDWR | O_NOCTTY);
        if (fd < 0 || grantpt(fd) != 0 || unlockpt(fd) != 0 || !(name = ptsname(fd))) {
            perror("cartlab_bridge: pty");
            exit(1);
        }
        /* Held open by the bridge too, so that the console closing or reopening its end never
           hangs the line up. Raw: no echo, no line discipline, 8 bits. */
        slave_fd = open(name, O_RDWR | O_NOCTTY);
        if (slave_fd < 0) {
            perror("cartlab_bridge: open the pty's slave");
            exit(1);
        }
        set_raw(slave_fd);
        set_raw(fd);
        fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
        printf("pty %s\n", name);
        fflush(stdout);
    } else {
        struct sockaddr_in bind_addr;
        if (parse_addr(opt.udp_bind, &bind_addr) != 0 || parse_addr(opt.udp_peer, &peer) != 0) {
            fprintf(stderr, "cartlab_bridge: addresses are IPv4 A.B.C.D:PORT\n");
            exit(2);
        }
        fd = socket(AF_INET, SOCK_DGRAM, 0);
        if (fd < 0 || bind(fd, (const struct sockaddr *)&bind_addr, sizeof bind_addr) != 0) {
            perror("cartlab_bridge: udp");
            exit(1);
        }
        fcntl(fd, F_SETFL, fcntl(fd, F_GETFL) | O_NONBLOCK);
        printf("udp %s peer %s\n", opt.udp_bind, opt.udp_peer);
        fflush(stdout);
    }
}

/* ---- the port's bookkeeping --------------------------------------------------------------- */

static struct {
    uint64_t samples_sent, samples_dropped, samples_corrupted, other_corrupted, garbage_runs, duplicates_sent;
    uint64_t samples_muted, frames_lost_disconnected, rx_bytes_discarded, foreign_datagrams;
    uint64_t unarmed_applied, unarmed_stale_seq_applied, max_unarmed_seq_behind;
    int64_t mute_first_unarmed_us, mute_first_trip_us;
    uint32_t mute_first_unarmed_behind;
    int tripped_once, braked_once, braking, disconnected, muted, armed_at_mute;
    double x1_at_trip, t_trip, brake_x0, brake_v0, brake_t0, stop_distance, brake_duration, max_stop_distance;
    uint32_t brake_start_reason, brake_end_reason;
    int32_t dac_now;
    struct {
        uint32_t start_reason, end_reason;
        double t0, x0, v0, duration, stop;
    } ep[16];
    unsigned n_ep;
} st;

static uint64_t mute_start_us, mute_end_us, disconnect_us, duration_us;

static void hw_read_encoders(void *ctx, int32_t *counts, uint8_t channels) {
    uint8_t i;
    (void)ctx;
    cart_advance((double)bridge_us() * 1e-6);
    counts[0] = (int32_t)floor(plant.x * opt.counts_per_m + 0.5);
    for (i = 1; i < channels; i++) counts[i] = 0;
}

static void hw_write_dac(void *ctx, int32_t code) {
    double f;
    (void)ctx;
    cart_advance((double)bridge_us() * 1e-6); /* the old force up to now: zero-order hold */
    f = (double)code / codes_per_volt * opt.n_per_volt;
    if (f > opt.force_limit_n) f = opt.force_limit_n;
    if (f < -opt.force_limit_n) f = -opt.force_limit_n;
    plant.force = f;
    st.dac_now = code;
}

static uint64_t hw_now_us(void *ctx) {
    (void)ctx;
    return bridge_us();
}

static int hw_send(void *ctx, uint8_t type, const uint8_t *frame, size_t len) {
    uint8_t buf[CL_MAX_FRAME];
    int corrupted = 0;
    (void)ctx;
    if (st.disconnected) {
        st.frames_lost_disconnected++;
        return 0;
    }
    if (type == CL_SAMPLE) {
        if (st.muted) {
            st.samples_muted++;
            return 0;
        }
        if (chance(opt.drop)) {
            st.samples_dropped++;
            return 0;
        }
    }
    memcpy(buf, frame, len);
    if (len > 1 && type != 0 && chance(opt.corrupt)) {
        /* One byte before the delimiter, to another non-zero value: the run stays one run. */
        size_t at = (size_t)(rng_u64() % (len - 1));
        uint8_t v = (uint8_t)(1 + rng_u64() % 255);
        if (v == buf[at]) v = (uint8_t)(v % 255 + 1);
        buf[at] = v;
        corrupted = 1;
    }
    if (line_put(buf, len) != 0) return -1;
    if (corrupted) {
        if (type == CL_SAMPLE)
            st.samples_corrupted++;
        else
            st.other_corrupted++;
    }
    if (type != CL_SAMPLE) return 0;
    st.samples_sent++;
    if (!corrupted && chance(opt.duplicate) && line_put(frame, len) == 0) st.duplicates_sent++;
    if (chance(opt.garbage)) {
        uint8_t junk[24];
        size_t n = 1 + (size_t)(rng_u64() % 20), i;
        for (i = 0; i < n; i++) junk[i] = (uint8_t)(1 + rng_u64() % 255);
        if (opt.pty) junk[n++] = 0x00; /* a run of its own between two frames */
        if (line_put(junk, n) == 0) st.garbage_runs++;
    }
    return 0;
}

static void hw_event(void *ctx, const cl_event *e) {
    (void)ctx;
    cart_advance((double)bridge_us() * 1e-6);
    switch (e->kind) {
    case CL_EV_COMMAND_APPLIED:
        if (!(e->a & CL_FLAG_ARMED)) {
            st.unarmed_applied++;
            if (e->c > 1) st.unarmed_stale_seq_applied++;
            if (e->c > st.max_unarmed_seq_behind) st.max_unarmed_seq_behind = e->c;
            if (mute_start_us && e->t_us >= mute_start_us && st.mute_first_unarmed_us < 0) {
                st.mute_first_unarmed_us = (int64_t)(e->t_us - mute_start_us);
                st.mute_first_unarmed_behind = e->c;
            }
        }
        break;
    case CL_EV_WATCHDOG_TRIP:
        st.tripped_once = 1;
        st.x1_at_trip = plant.x;
        st.t_trip = plant.t;
        plant.max_x_after_trip = plant.x;
        if (mute_start_us && e->t_us >= mute_start_us && st.mute_first_trip_us < 0)
            st.mute_first_trip_us = (int64_t)(e->t_us - mute_start_us);
        break;
    case CL_EV_BRAKE_START:
        st.braking = 1;
        st.brake_x0 = plant.x;
        st.brake_v0 = plant.v;
        st.brake_t0 = plant.t;
        st.brake_start_reason = e->a;
        break;
    case CL_EV_BRAKE_END:
        st.braking = 0;
        st.braked_once = 1;
        st.stop_distance = plant.x - st.brake_x0;
        if (fabs(st.stop_distance) > fabs(st.max_stop_distance)) st.max_stop_distance = st.stop_distance;
        st.brake_duration = plant.t - st.brake_t0;
        st.brake_end_reason = e->a;
        if (st.n_ep < sizeof st.ep / sizeof st.ep[0]) {
            st.ep[st.n_ep].start_reason = st.brake_start_reason;
            st.ep[st.n_ep].end_reason = e->a;
            st.ep[st.n_ep].t0 = st.brake_t0;
            st.ep[st.n_ep].x0 = st.brake_x0;
            st.ep[st.n_ep].v0 = st.brake_v0;
            st.ep[st.n_ep].duration = st.brake_duration;
            st.ep[st.n_ep].stop = st.stop_distance;
            st.n_ep++;
        }
        break;
    default:
        break;
    }
}

/* ---- signals ------------------------------------------------------------------------------ */

static volatile sig_atomic_t stop_requested;
static void on_signal(int sig) {
    (void)sig;
    stop_requested = 1;
}

/* ---- the loop ----------------------------------------------------------------------------- */

static cl_bridge bridge;
static uint64_t overruns;

static void receive(int process) {
    uint8_t buf[512];
    for (;;) {
        if (opt.pty) {
            ssize_t n = read(fd, buf, sizeof buf);
            if (n <= 0) return;
            if (process)
                cl_rx_bytes(&bridge, buf, (size_t)n);
            else
                st.rx_bytes_discarded += (uint64_t)n;
        } else {
            struct sockaddr_in from;
            socklen_t fl = sizeof from;
            ssize_t n = recvfrom(fd, buf, sizeof buf, 0, (struct sockaddr *)&from, &fl);
            if (n < 0) return;
            if (from.sin_addr.s_addr != peer.sin_addr.s_addr || from.sin_port != peer.sin_port) {
                st.foreign_datagrams++; /* only the console's datagrams */
                continue;
            }
            if (process)
                cl_rx_datagram(&bridge, buf, (size_t)n);
            else
                st.rx_bytes_discarded += (uint64_t)n;
        }
    }
}

/* Waits for input, the line's room, or `until_us` of bridge time (whichever first). */
static void wait_until(uint64_t until_us, uint64_t now) {
    fd_set rd, wr;
    struct timespec ts;
    uint64_t d = until_us > now ? until_us - now : 0;
    FD_ZERO(&rd);
    FD_ZERO(&wr);
    FD_SET(fd, &rd);
    if (txq_len) FD_SET(fd, &wr);
    ts.tv_sec = (time_t)(d / 1000000u);
    ts.tv_nsec = (long)(d % 1000000u) * 1000L;
    pselect(fd + 1, &rd, txq_len ? &wr : NULL, NULL, &ts, NULL);
}

static uint64_t instant_us(uint64_t k) { return k * 1000000u / opt.rate_hz; }

static const char *reason_start(uint32_t r) { return r == 1 ? "watchdog" : "brake-command"; }
static const char *reason_end(uint32_t r) { return r == 1 ? "v-stop" : r == 2 ? "brake-max" : "armed-command"; }

static void print_json(void) {
    const cl_counters *n = &bridge.n;
    printf("{\"samples_latched\":%llu,\"samples_sent\":%llu,\"samples_dropped\":%llu,\"samples_corrupted\":%llu,"
           "\"other_corrupted\":%llu,\"garbage_runs\":%llu,\"duplicates_sent\":%llu,\"samples_muted\":%llu,"
           "\"frames_lost_disconnected\":%llu,\"tx_dropped\":%llu,\"overruns\":%llu,",
           (unsigned long long)n->samples, (unsigned long long)st.samples_sent,
           (unsigned long long)st.samples_dropped, (unsigned long long)st.samples_corrupted,
           (unsigned long long)st.other_corrupted, (unsigned long long)st.garbage_runs,
           (unsigned long long)st.duplicates_sent, (unsigned long long)st.samples_muted,
           (unsigned long long)st.frames_lost_disconnected, (unsigned long long)n->tx_dropped,
           (unsigned long long)overruns);
    printf("\"hellos_sent\":%llu,\"pongs_sent\":%llu,\"errors_sent\":%llu,\"frames_ok\":%llu,"
           "\"bad_frames_received\":%llu,\"unexpected_received\":%llu,\"foreign_datagrams\":%llu,"
           "\"commands_received\":%llu,\"commands_applied\":%llu,\"commands_stale\":%llu,"
           "\"armed_applied\":%llu,\"unarmed_applied\":%llu,\"unarmed_stale_seq_applied\":%llu,"
           "\"max_unarmed_seq_behind\":%llu,",
           (unsigned long long)n->hellos, (unsigned long long)n->pongs, (unsigned long long)n->errors_sent,
           (unsigned long long)n->frames_ok, (unsigned long long)n->bad_frames,
           (unsigned long long)n->unexpected, (unsigned long long)st.foreign_datagrams,
           (unsigned long long)n->commands, (unsigned long long)n->commands_applied,
           (unsigned long long)n->commands_stale, (unsigned long long)n->armed_applied,
           (unsigned long long)n->unarmed_applied, (unsigned long long)n->unarmed_not_current,
           (unsigned long long)st.max_unarmed_seq_behind);
    if (st.mute_first_unarmed_us >= 0)
        printf("\"mute_first_unarmed_after_us\":%lld,\"mute_first_unarmed_seq_behind\":%lu,",
               (long long)st.mute_first_unarmed_us, (unsigned long)st.mute_first_unarmed_behind);
    else
        printf("\"mute_first_unarmed_after_us\":null,\"mute_first_unarmed_seq_behind\":null,");
    if (st.mute_first_trip_us >= 0)
        printf("\"mute_first_trip_after_us\":%lld,", (long long)st.mute_first_trip_us);
    else
        printf("\"mute_first_trip_after_us\":null,");
    printf("\"armed_at_mute\":%s,", st.armed_at_mute ? "true" : "false");
    printf("\"watchdog_trips\":%llu,\"failsafe_trips\":%llu,\"failsafe_configured\":%s,\"failsafes_refused\":%llu,",
           (unsigned long long)n->watchdog_trips, (unsigned long long)n->brake_episodes,
           bridge.fs_held ? "true" : "false", (unsigned long long)n->failsafes_refused);
    if (bridge.fs_held)
        printf("\"failsafe\":{\"brake_gain_q16\":%ld,\"brake_limit_dac\":%lu,\"v_stop_counts_per_s\":%lu,"
               "\"brake_max_us\":%lu},",
               (long)bridge.fs.brake_gain_q16, (unsigned long)bridge.fs.brake_limit_dac,
               (unsigned long)bridge.fs.v_stop_counts_per_s, (unsigned long)bridge.fs.brake_max_us);
    if (st.tripped_once)
        printf("\"t_trip_s\":%.6f,\"x1_at_trip_m\":%.9g,\"max_x1_after_trip_m\":%.9g,", st.t_trip, st.x1_at_trip,
               plant.max_x_after_trip);
    else
        printf("\"t_trip_s\":null,\"x1_at_trip_m\":null,\"max_x1_after_trip_m\":null,");
    if (st.braked_once)
        printf("\"brake_start_reason\":\"%s\",\"brake_end_reason\":\"%s\",\"brake_v0_m_per_s\":%.9g,"
               "\"brake_duration_s\":%.6f,\"stop_distance_m\":%.9g,\"max_stop_distance_m\":%.9g,",
               reason_start(st.brake_start_reason), reason_end(st.brake_end_reason),
               st.brake_v0, st.brake_duration, st.stop_distance, st.max_stop_distance);
    else
        printf("\"stop_distance_m\":null,");
    {
        unsigned i;
        printf("\"braking_episodes\":[");
        for (i = 0; i < st.n_ep; i++)
            printf("%s{\"start\":\"%s\",\"end\":\"%s\",\"t_s\":%.6f,\"x1_m\":%.9g,\"v1_m_per_s\":%.9g,"
                   "\"duration_s\":%.6f,\"stop_distance_m\":%.9g}",
                   i ? "," : "", reason_start(st.ep[i].start_reason), reason_end(st.ep[i].end_reason), st.ep[i].t0,
                   st.ep[i].x0, st.ep[i].v0, st.ep[i].duration, st.ep[i].stop);
        printf("],");
    }
    printf("\"braking_at_end\":%s,\"rtt_last_us\":%llu,\"dac_final\":%ld,\"x1_m\":%.9g,\"v1_m_per_s\":%.9g,"
           "\"max_x1_m\":%.9g,\"t_s\":%.6f}\n",
           st.braking ? "true" : "false", (unsigned long long)n->rtt_last_us, (long)st.dac_now, plant.x, plant.v,
           plant.max_x, plant.t);
    fflush(stdout);
}

int main(int argc, char **argv) {
    struct sigaction sa;
    cl_config cfg;
    cl_hw hw;
    uint64_t k = 0;

    parse(argc, argv, &opt);
    rng_state = opt.seed;
    codes_per_volt = ldexp(1.0, (int)opt.dac_bits - 1) / opt.full_scale_v;
    plant.x = opt.x0_m;
    plant.max_x = plant.x;
    st.mute_first_unarmed_us = -1;
    st.mute_first_trip_us = -1;

    memset(&sa, 0, sizeof sa);
    sa.sa_handler = on_signal;
    sigemptyset(&sa.sa_mask);
    sigaction(SIGINT, &sa, NULL);
    sigaction(SIGTERM, &sa, NULL);
    signal(SIGPIPE, SIG_IGN);

    clock_gettime(CLOCK_MONOTONIC, &t0);
    open_carriage();

    if (opt.start_on_rx) {
        /* As if the bridge were powered up with the console already listening. */
        uint64_t limit = (uint64_t)(opt.start_timeout_s * 1e6);
        for (;;) {
            fd_set rd;
            struct timespec ts = {0, 20000000L};
            if (stop_requested || mono_us() > limit) {
                fprintf(stderr, "cartlab_bridge: nothing received; not started\n");
                print_json();
                return 3;
            }
            FD_ZERO(&rd);
            FD_SET(fd, &rd);
            if (pselect(fd + 1, &rd, NULL, NULL, &ts, NULL) > 0) break;
        }
    }
    start_us = mono_us();
    plant.t = 0;
    duration_us = opt.duration_s > 0 ? (uint64_t)(opt.duration_s * 1e6) : UINT64_MAX;
    disconnect_us = opt.disconnect_after_s > 0 ? (uint64_t)(opt.disconnect_after_s * 1e6) : UINT64_MAX;
    mute_start_us = opt.mute_after_s > 0 ? (uint64_t)(opt.mute_after_s * 1e6) : 0;
    mute_end_us = mute_start_us + (uint64_t)(opt.mute_for_s * 1e6);

    memset(&cfg, 0, sizeof cfg);
    cfg.bridge_id = opt.bridge_id;
    cfg.sample_rate_hz = opt.rate_hz;
    cfg.watchdog_us = opt.watchdog_us;
    cfg.channels = 1;
    cfg.dac_bits = (uint8_t)opt.dac_bits;
    cfg.stream = (uint8_t)opt.pty;
    cfg.error_interval_us = opt.error_interval_us;
    memset(&hw, 0, sizeof hw);
    hw.read_encoders = hw_read_encoders;
    hw.write_dac = hw_write_dac;
    hw.now_us = hw_now_us;
    hw.send = hw_send;
    hw.event = hw_event;
    cl_init(&bridge, &cfg, &hw);

    while (!stop_requested) {
        uint64_t t = bridge_us(), due = instant_us(k), wake;
        if (t >= duration_us) break;
        st.disconnected = t >= disconnect_us;
        if (!st.muted && mute_start_us && t >= mute_start_us && t < mute_end_us)
            st.armed_at_mute = (cl_status(&bridge) & CL_ST_ARMED) != 0;
        st.muted = mute_start_us && t >= mute_start_us && t < mute_end_us;
        if (t >= due) {
            uint32_t missed = 0;
            while (t >= instant_us(k + 1)) { /* instants this host could not serve */
                k++;
                missed++;
            }
            if (missed) {
                overruns += missed;
                cl_overrun(&bridge, missed);
            }
            cl_sample(&bridge);
            k++;
            continue;
        }
        if (opt.pty && !st.disconnected) tx_flush();
        wake = due;
        if (cl_deadline_us(&bridge) < wake) wake = cl_deadline_us(&bridge);
        if (duration_us < wake) wake = duration_us;
        wait_until(wake, t);
        receive(!st.disconnected);
        cl_poll(&bridge);
    }
    cart_advance((double)bridge_us() * 1e-6);
    if (opt.linger_s > 0) {
        /* Idle, the line held open so that the console reads what is in flight before a
           hang-up would discard it. Nothing is processed or sent. */
        uint64_t end = mono_us() + (uint64_t)(opt.linger_s * 1e6);
        while (!stop_requested && mono_us() < end) {
            uint64_t m = mono_us();
            if (opt.pty) tx_flush();
            wait_until(end - start_us, m - start_us);
            receive(0);
        }
    }
    print_json();
    if (slave_fd >= 0) close(slave_fd);
    close(fd);
    return 0;
}

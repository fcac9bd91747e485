/* cartlab_bridge.c: the protocol core of the reference bridge (see cartlab_bridge.h).
 * Every rule below cites the section of rigs/README.md it comes from. */
#include "cartlab_bridge.h"

#include <string.h>

/* ---- little-endian fields ("At a glance": integers are little-endian) ------------------- */

static void wr_u16(uint8_t *p, uint16_t v) {
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}
static void wr_u32(uint8_t *p, uint32_t v) {
    int i;
    for (i = 0; i < 4; i++) p[i] = (uint8_t)(v >> (8 * i));
}
static void wr_u64(uint8_t *p, uint64_t v) {
    int i;
    for (i = 0; i < 8; i++) p[i] = (uint8_t)(v >> (8 * i));
}
static uint16_t rd_u16(const uint8_t *p) { return (uint16_t)(p[0] | (uint16_t)(p[1] << 8)); }
static uint32_t rd_u32(const uint8_t *p) {
    return (uint32_t)p[0] | (uint32_t)p[1] << 8 | (uint32_t)p[2] << 16 | (uint32_t)p[3] << 24;
}
static uint64_t rd_u64(const uint8_t *p) { return (uint64_t)rd_u32(p) | (uint64_t)rd_u32(p + 4) << 32; }
/* Two's complement without implementation-defined conversions. */
static int32_t as_i32(uint32_t v) {
    return v <= 0x7FFFFFFFu ? (int32_t)v : (int32_t)(v - 0x80000000u) - (int32_t)0x7FFFFFFF - 1;
}

/* ---- CRC-32 ("CRC-32") ------------------------------------------------------------------ */

uint32_t cl_crc32(const uint8_t *p, size_t n) {
    uint32_t crc = 0xFFFFFFFFu;
    while (n--) {
        int k;
        crc ^= *p++;
        for (k = 0; k < 8; k++) crc = (crc >> 1) ^ (0xEDB88320u & (0u - (crc & 1u)));
    }
    return crc ^ 0xFFFFFFFFu;
}

/* ---- COBS ("COBS") ---------------------------------------------------------------------- */

size_t cl_cobs_encode(const uint8_t *src, size_t n, uint8_t *dst) {
    size_t code_at = 0, out = 1, i;
    uint8_t code = 1;
    for (i = 0; i < n; i++) {
        if (src[i] != 0) {
            dst[out++] = src[i];
            code++;
        }
        if (src[i] == 0 || (code == 0xFF && i + 1 < n)) {
            dst[code_at] = code;
            code_at = out++;
            code = 1;
        }
    }
    dst[code_at] = code;
    return out;
}

int cl_cobs_decode(const uint8_t *src, size_t n, uint8_t *dst) {
    size_t at = 0, out = 0, j;
    while (at < n) {
        uint8_t code = src[at];
        if (code == 0 || at + code > n) return -1;
        for (j = at + 1; j < at + code; j++) {
            if (src[j] == 0) return -1;
            dst[out++] = src[j];
        }
        at += code;
        if (code != 0xFF && at < n) dst[out++] = 0;
    }
    return (int)out;
}

/* ---- Framing ("Framing") ---------------------------------------------------------------- */

size_t cl_frame_encode(const uint8_t *payload, size_t n, uint8_t *f) {
    uint8_t raw[CL_MAX_PAYLOAD + 4];
    size_t m;
    memcpy(raw, payload, n);
    wr_u32(raw + n, cl_crc32(payload, n));
    m = cl_cobs_encode(raw, n + 4, f);
    f[m] = 0x00;
    return m + 1;
}

/* A run (delimiter excluded) to a payload: its length, or CL_RX_BAD. */
static int run_to_payload(const uint8_t *run, size_t n, uint8_t *payload) {
    int m;
    if (n > CL_MAX_RUN) return CL_RX_BAD; /* overlong */
    m = cl_cobs_decode(run, n, payload);
    if (m < 4) return CL_RX_BAD; /* malformed, or too short for a CRC */
    if (rd_u32(payload + m - 4) != cl_crc32(payload, (size_t)m - 4)) return CL_RX_BAD;
    return m - 4;
}

int cl_rx_push(cl_rx *rx, uint8_t byte, uint8_t *payload) {
    size_t n;
    int overlong;
    if (byte != 0x00) {
        if (rx->len < sizeof rx->buf)
            rx->buf[rx->len++] = byte;
        else
            rx->overlong = 1;
        return CL_RX_NONE;
    }
    n = rx->len;
    overlong = rx->overlong;
    rx->len = 0;
    rx->overlong = 0;
    if (n == 0 && !overlong) return CL_RX_NONE; /* empty run: skipped silently */
    if (overlong) return CL_RX_BAD;             /* longer than 33 bytes: discarded undecoded */
    return run_to_payload(rx->buf, n, payload);
}

int cl_rx_datagram_frame(const uint8_t *d, size_t n, uint8_t *payload) {
    size_t i;
    /* "Carriage": one frame per datagram, delimiter included; longer than 34 bytes, not
       ending in 0x00, or holding a 0x00 before its end: dropped whole. A lone 0x00 is a
       datagram of only 0x00s ("What the console counts"): dropped too. */
    if (n == 0 || n > CL_MAX_FRAME || d[n - 1] != 0x00) return CL_RX_BAD;
    for (i = 0; i + 1 < n; i++)
        if (d[i] == 0x00) return CL_RX_BAD;
    if (n == 1) return CL_RX_BAD;
    return run_to_payload(d, n - 1, payload);
}

/* ---- Messages ("Messages") -------------------------------------------------------------- */

int cl_decode_payload(const uint8_t *p, size_t n, cl_msg *m) {
    uint8_t type;
    if (n < 2) return CL_DEC_LENGTH;
    /* "check the payload: version, then type, then the exact length for the type ..., then
       the fields' ranges" */
    if (p[1] != CL_PROTOCOL_VERSION) return CL_DEC_VERSION;
    type = p[0];
    m->type = type;
    switch (type) {
    case CL_HELLO:
        if (n != CL_HELLO_LEN) return CL_DEC_LENGTH;
        m->u.hello.bridge_id = rd_u32(p + 2);
        m->u.hello.sample_rate_hz = rd_u32(p + 6);
        m->u.hello.channels = p[10];
        m->u.hello.dac_bits = p[11];
        m->u.hello.watchdog_us = rd_u32(p + 12);
        if (p[10] < 1 || p[10] > 3 || p[11] < 2 || p[11] > 32 || m->u.hello.sample_rate_hz < 1 ||
            m->u.hello.watchdog_us < 1)
            return CL_DEC_FIELD;
        return CL_DEC_OK;
    case CL_SAMPLE: {
        unsigned i;
        if (n < 16) return CL_DEC_LENGTH;
        if (p[15] < 1 || p[15] > 3) return CL_DEC_LENGTH; /* channels checked before the length */
        if (n != CL_SAMPLE_LEN(p[15])) return CL_DEC_LENGTH;
        if (p[14] & 0xC0u) return CL_DEC_FIELD;
        m->u.sample.seq = rd_u32(p + 2);
        m->u.sample.t_us = rd_u64(p + 6);
        m->u.sample.status = p[14];
        m->u.sample.channels = p[15];
        for (i = 0; i < 3; i++) m->u.sample.counts[i] = i < p[15] ? as_i32(rd_u32(p + 16 + 4 * i)) : 0;
        return CL_DEC_OK;
    }
    case CL_COMMAND:
        if (n != CL_COMMAND_LEN) return CL_DEC_LENGTH;
        /* bits 2-7 are 0; brake and armed both set is rejected */
        if ((p[10] & 0xFCu) != 0 || (p[10] & 0x03u) == 0x03u) return CL_DEC_FIELD;
        m->u.command.seq = rd_u32(p + 2);
        m->u.command.dac = as_i32(rd_u32(p + 6));
        m->u.command.flags = p[10];
        return CL_DEC_OK;
    case CL_PING:
        if (n != CL_PING_LEN) return CL_DEC_LENGTH;
        m->u.ping.nonce = rd_u32(p + 2);
        m->u.ping.console_t_us = rd_u64(p + 6);
        return CL_DEC_OK;
    case CL_PONG:
        if (n != CL_PONG_LEN) return CL_DEC_LENGTH;
        m->u.pong.nonce = rd_u32(p + 2);
        m->u.pong.console_t_us = rd_u64(p + 6);
        m->u.pong.bridge_t_us = rd_u64(p + 14);
        return CL_DEC_OK;
    case CL_ERROR:
        if (n != CL_ERROR_LEN) return CL_DEC_LENGTH;
        m->u.error.code = rd_u16(p + 2);
        m->u.error.detail = rd_u32(p + 4);
        return CL_DEC_OK;
    case CL_FAILSAFE:
    case CL_FAILSAFE_ACK:
        /* The ranges of the Failsafe's fields are what a bridge "cannot honour": answered with
           Error 0x0006 by the bridge ("Failsafe braking"), not a layout error. */
        if (n != CL_FAILSAFE_LEN) return CL_DEC_LENGTH;
        m->u.failsafe.brake_gain_q16 = as_i32(rd_u32(p + 2));
        m->u.failsafe.brake_limit_dac = rd_u32(p + 6);
        m->u.failsafe.v_stop_counts_per_s = rd_u32(p + 10);
        m->u.failsafe.brake_max_us = rd_u32(p + 14);
        return CL_DEC_OK;
    default:
        return CL_DEC_TYPE;
    }
}

size_t cl_encode_payload(const cl_msg *m, uint8_t *p) {
    p[0] = m->type;
    p[1] = CL_PROTOCOL_VERSION;
    switch (m->type) {
    case CL_HELLO:
        wr_u32(p + 2, m->u.hello.bridge_id);
        wr_u32(p + 6, m->u.hello.sample_rate_hz);
        p[10] = m->u.hello.channels;
        p[11] = m->u.hello.dac_bits;
        wr_u32(p + 12, m->u.hello.watchdog_us);
        return CL_HELLO_LEN;
    case CL_SAMPLE: {
        unsigned i, ch = m->u.sample.channels;
        if (ch < 1 || ch > 3) return 0;
        wr_u32(p + 2, m->u.sample.seq);
        wr_u64(p + 6, m->u.sample.t_us);
        p[14] = m->u.sample.status;
        p[15] = (uint8_t)ch;
        for (i = 0; i < ch; i++) wr_u32(p + 16 + 4 * i, (uint32_t)m->u.sample.counts[i]);
        return CL_SAMPLE_LEN(ch);
    }
    case CL_COMMAND:
        wr_u32(p + 2, m->u.command.seq);
        wr_u32(p + 6, (uint32_t)m->u.command.dac);
        p[10] = m->u.command.flags;
        return CL_COMMAND_LEN;
    case CL_PING:
        wr_u32(p + 2, m->u.ping.nonce);
        wr_u64(p + 6, m->u.ping.console_t_us);
        return CL_PING_LEN;
    case CL_PONG:
        wr_u32(p + 2, m->u.pong.nonce);
        wr_u64(p + 6, m->u.pong.console_t_us);
        wr_u64(p + 14, m->u.pong.bridge_t_us);
        return CL_PONG_LEN;
    case CL_ERROR:
        wr_u16(p + 2, m->u.error.code);
        wr_u32(p + 4, m->u.error.detail);
        return CL_ERROR_LEN;
    case CL_FAILSAFE:
    case CL_FAILSAFE_ACK:
        wr_u32(p + 2, (uint32_t)m->u.failsafe.brake_gain_q16);
        wr_u32(p + 6, m->u.failsafe.brake_limit_dac);
        wr_u32(p + 10, m->u.failsafe.v_stop_counts_per_s);
        wr_u32(p + 14, m->u.failsafe.brake_max_us);
        return CL_FAILSAFE_LEN;
    default:
        return 0;
    }
}

/* ---- the bridge ------------------------------------------------------------------------- */

static uint64_t now(cl_bridge *b) { return b->hw.now_us(b->hw.ctx); }

static void emit(cl_bridge *b, cl_event_kind kind, uint64_t t, uint32_t a, uint32_t bb, uint32_t c, int32_t code) {
    cl_event ev;
    if (!b->hw.event) return;
    ev.kind = kind;
    ev.t_us = t;
    ev.a = a;
    ev.b = bb;
    ev.c = c;
    ev.code = code;
    b->hw.event(b->hw.ctx, &ev);
}

static void send_msg(cl_bridge *b, const cl_msg *m) {
    uint8_t payload[CL_MAX_PAYLOAD], frame[CL_MAX_FRAME];
    size_t n = cl_encode_payload(m, payload), f;
    if (n == 0) return;
    f = cl_frame_encode(payload, n, frame);
    /* "Writes never wait": a frame the line cannot take is dropped and counted. */
    if (b->hw.send(b->hw.ctx, m->type, frame, f) != 0) b->n.tx_dropped++;
}

static void send_hello(cl_bridge *b, uint64_t t) {
    cl_msg m;
    m.type = CL_HELLO;
    m.u.hello.bridge_id = b->cfg.bridge_id;
    m.u.hello.sample_rate_hz = b->cfg.sample_rate_hz;
    m.u.hello.channels = b->cfg.channels;
    m.u.hello.dac_bits = b->cfg.dac_bits;
    m.u.hello.watchdog_us = b->cfg.watchdog_us;
    send_msg(b, &m);
    b->n.hellos++;
    b->next_hello_us = t + 1000000u; /* "about once a second while it is not armed" */
}

static void send_error(cl_bridge *b, uint16_t code, uint32_t detail, uint64_t t) {
    cl_msg m;
    /* "A bridge need not send any, and may rate-limit them": codes 1, 2, 3 and 5 can come at
       the sampling rate, so at most one each per error_interval_us. */
    if (code <= 5 && code != CL_ERR_WATCHDOG && b->cfg.error_interval_us) {
        if (b->error_sent_once[code] && t - b->last_error_us[code] < b->cfg.error_interval_us) return;
        b->error_sent_once[code] = 1;
        b->last_error_us[code] = t;
    }
    m.type = CL_ERROR;
    m.u.error.code = code;
    m.u.error.detail = detail;
    send_msg(b, &m);
    b->n.errors_sent++;
}

static int32_t dac_min(const cl_bridge *b) {
    return b->cfg.dac_bits >= 32 ? (int32_t)(-2147483647 - 1) : -(int32_t)(1u << (b->cfg.dac_bits - 1));
}
static int32_t dac_max(const cl_bridge *b) {
    return b->cfg.dac_bits >= 32 ? (int32_t)2147483647 : (int32_t)((1u << (b->cfg.dac_bits - 1)) - 1u);
}

static void write_dac(cl_bridge *b, int32_t code) {
    b->dac = code;
    b->hw.write_dac(b->hw.ctx, code);
}

uint8_t cl_status(const cl_bridge *b) {
    uint8_t s = 0;
    if (b->tripped) s |= CL_ST_WATCHDOG;
    if (b->armed && !b->tripped && !b->braking) s |= CL_ST_ARMED;
    if (b->fs_held) s |= CL_ST_FAILSAFE_READY;
    if (b->braking) s |= CL_ST_BRAKING;
    return s;
}

static void brake_end(cl_bridge *b, uint64_t t, uint32_t reason) {
    b->braking = 0;
    emit(b, CL_EV_BRAKE_END, t, reason, 0, 0, 0);
}

/* "The law": one step from the channel-0 counts c (now) and c1 (the instant before). */
static void brake_law(cl_bridge *b, uint64_t t, int32_t c, int32_t c1) {
    int64_t v = ((int64_t)c - (int64_t)c1) * (int64_t)b->cfg.sample_rate_hz;
    int64_t g = b->fs.brake_gain_q16, lim = (int64_t)b->fs.brake_limit_dac, code;
    uint64_t av = v < 0 ? (uint64_t)(-v) : (uint64_t)v;
    if (av <= b->fs.v_stop_counts_per_s || t - b->brake_start_us >= b->fs.brake_max_us) {
        write_dac(b, 0);
        brake_end(b, t, av <= b->fs.v_stop_counts_per_s ? 1u : 2u);
        return;
    }
    /* dac = −(g·v)/65536, 64-bit, truncated toward zero; a product beyond 64 bits is far past
       any limit, so it saturates to the limit in the product's direction. */
    if (av > (uint64_t)INT64_MAX / (uint64_t)(g < 0 ? -g : g)) {
        code = ((g < 0) != (v < 0)) ? lim : -lim;
    } else {
        code = -(g * v) / 65536;
        if (code > lim) code = lim;
        if (code < -lim) code = -lim;
    }
    write_dac(b, (int32_t)code);
}

static void brake_start(cl_bridge *b, uint64_t t, uint32_t why) {
    b->braking = 1;
    b->brake_start_us = t;
    b->n.brake_episodes++;
    emit(b, CL_EV_BRAKE_START, t, why, 0, 0, 0);
    /* "At the instant braking starts ..., the code is computed from the last two latched
       counts at once." Before two instants have been latched there is no velocity: v = 0. */
    if (b->latched >= 2)
        brake_law(b, t, b->counts[0], b->prev_count0);
    else
        brake_law(b, t, b->counts[0], b->counts[0]);
}

static void trip(cl_bridge *b, uint64_t t) {
    uint64_t since = t - b->last_applied_us;
    b->tripped = 1;
    b->n.watchdog_trips++;
    emit(b, CL_EV_WATCHDOG_TRIP, t, 0, 0, since > 0xFFFFFFFFu ? 0xFFFFFFFFu : (uint32_t)since, 0);
    /* "the output goes to 0 V at once, or, with a Failsafe held, braking starts at once" */
    if (b->braking) {
        /* already braking (a brake Command): it goes on */
    } else if (b->fs_held) {
        brake_start(b, t, 1);
    } else {
        write_dac(b, 0);
    }
    send_error(b, CL_ERR_WATCHDOG, since > 0xFFFFFFFFu ? 0xFFFFFFFFu : (uint32_t)since, t);
}

static void check_watchdog(cl_bridge *b, uint64_t t) {
    /* The trip latches: a timer that runs out again while tripped is not another trip. */
    if (!b->tripped && t >= b->wd_deadline_us) trip(b, t);
}

void cl_poll(cl_bridge *b) { check_watchdog(b, now(b)); }

uint64_t cl_deadline_us(const cl_bridge *b) { return b->tripped ? UINT64_MAX : b->wd_deadline_us; }

void cl_init(cl_bridge *b, const cl_config *cfg, const cl_hw *hw) {
    uint64_t t;
    memset(b, 0, sizeof *b);
    b->cfg = *cfg;
    b->hw = *hw;
    t = now(b);
    /* "The bridge starts unarmed, with the output at 0 V." */
    write_dac(b, 0);
    b->last_applied_us = t;
    b->wd_deadline_us = t + cfg->watchdog_us; /* bit 2 once watchdog_us has passed since start-up */
    if (cfg->stream) {
        /* "A bridge should send one 0x00 at start-up." */
        static const uint8_t zero = 0x00;
        if (b->hw.send(b->hw.ctx, 0, &zero, 1) != 0) b->n.tx_dropped++;
    }
    send_hello(b, t); /* "at start-up" */
}

void cl_overrun(cl_bridge *b, uint32_t missed) {
    if (missed == 0) return;
    b->n.overruns += missed;
    send_error(b, CL_ERR_OVERRUN, missed, now(b));
}

void cl_sample(cl_bridge *b) {
    cl_msg m;
    unsigned i;
    uint64_t t = now(b);
    check_watchdog(b, t);
    b->prev_count0 = b->counts[0];
    b->hw.read_encoders(b->hw.ctx, b->counts, b->cfg.channels);
    if (b->latched < 2) b->latched++;
    if (b->braking) brake_law(b, t, b->counts[0], b->latched >= 2 ? b->prev_count0 : b->counts[0]);
    b->prev_t_us = b->latest_t_us;
    b->latest_t_us = t;
    b->latest_seq = b->next_seq++; /* +1 per sample, wrapping */
    b->have_sample = 1;
    m.type = CL_SAMPLE;
    m.u.sample.seq = b->latest_seq;
    m.u.sample.t_us = t;
    m.u.sample.status = (uint8_t)(cl_status(b) | (b->hw.read_status ? (b->hw.read_status(b->hw.ctx) & 0x03u) : 0u));
    m.u.sample.channels = b->cfg.channels;
    for (i = 0; i < 3; i++) m.u.sample.counts[i] = i < b->cfg.channels ? b->counts[i] : 0;
    send_msg(b, &m);
    b->n.samples++;
    if (!(cl_status(b) & CL_ST_ARMED) && t >= b->next_hello_us) send_hello(b, t);
}

static void on_command(cl_bridge *b, const cl_command *c, uint64_t t) {
    uint32_t behind = b->latest_seq - c->seq;
    int armed = (c->flags & CL_FLAG_ARMED) != 0;
    int32_t code;
    b->n.commands++;
    if (armed) {
        /* "Sequence numbers and timing": current = the latest Sample's seq or the one before,
           modulo 2^32, and no older than the last armed Command applied (unarmed ones, applied
           whatever their seq, do not move this mark). */
        int current = b->have_sample && behind <= 1u;
        int not_older = !b->have_applied || (c->seq - b->last_applied_seq) < 0x80000000u;
        if (!current || !not_older) {
            b->n.commands_stale++;
            emit(b, CL_EV_COMMAND_STALE, t, c->flags, c->seq, behind, c->dac);
            send_error(b, CL_ERR_STALE_COMMAND, c->seq, t);
            return;
        }
        if (b->have_sample) {
            uint64_t sent = behind == 0 ? b->latest_t_us : b->prev_t_us;
            b->n.rtt_last_us = t - sent;
        }
        code = c->dac;
        if (code < dac_min(b)) code = dac_min(b); /* "A bridge that receives one saturates it" */
        if (code > dac_max(b)) code = dac_max(b);
        /* "The next valid armed Command clears bit 2 and is applied"; "An armed Command that
           the bridge applies ends braking". */
        b->tripped = 0;
        if (b->braking) brake_end(b, t, 3);
        b->armed = 1;
        write_dac(b, code);
        b->n.armed_applied++;
        b->have_applied = 1;
        b->last_applied_seq = c->seq;
    } else {
        /* "The bridge applies an unarmed Command when it arrives, whatever its seq: 0 V (or,
           with the brake flag and a Failsafe held, the start of braking)." Unarmed Commands
           do not end braking, nor clear a trip. */
        b->armed = 0;
        if (b->braking) {
            /* goes on braking */
        } else if ((c->flags & CL_FLAG_BRAKE) && b->fs_held) {
            brake_start(b, t, 2);
        } else {
            write_dac(b, 0);
        }
        b->n.unarmed_applied++;
        if (!b->have_sample || behind > 1u) b->n.unarmed_not_current++;
    }
    /* "Every applied Command, armed or not, restarts a timer of watchdog_us." */
    b->last_applied_us = t;
    b->wd_deadline_us = t + b->cfg.watchdog_us;
    b->n.commands_applied++;
    emit(b, CL_EV_COMMAND_APPLIED, t, c->flags, c->seq, behind, b->dac);
}

static void on_failsafe(cl_bridge *b, const cl_failsafe *f, uint64_t t) {
    cl_msg ack;
    uint32_t bad = 0;
    /* "a zero gain, a limit beyond its DAC, a zero brake_max_us": Error 0x0006 with the
       offset of the first such field, and the bridge keeps what it had. */
    if (f->brake_gain_q16 == 0)
        bad = 2;
    else if (f->brake_limit_dac < 1u || f->brake_limit_dac > (uint32_t)dac_max(b))
        bad = 6;
    else if (f->brake_max_us < 1u)
        bad = 14;
    if (bad) {
        b->n.failsafes_refused++;
        emit(b, CL_EV_FAILSAFE_REFUSED, t, 0, 0, bad, 0);
        send_error(b, CL_ERR_FAILSAFE_REFUSED, bad, t);
        return;
    }
    b->fs = *f;
    b->fs_held = 1;
    b->n.failsafes_held++;
    emit(b, CL_EV_FAILSAFE_HELD, t, 0, 0, 0, 0);
    ack.type = CL_FAILSAFE_ACK;
    ack.u.failsafe = b->fs; /* "the same four fields ..., as the bridge now holds them" */
    send_msg(b, &ack);
    b->n.failsafe_acks++;
}

static void on_payload(cl_bridge *b, const uint8_t *p, int n) {
    cl_msg m;
    uint64_t t = now(b);
    int r;
    check_watchdog(b, t);
    if (n < 0) {
        b->n.bad_frames++;
        b->bad_frame_count++;
        emit(b, CL_EV_BAD_FRAME, t, 0, 0, 0, 0);
        send_error(b, CL_ERR_BAD_FRAME, b->bad_frame_count, t);
        return;
    }
    r = cl_decode_payload(p, (size_t)n, &m);
    if (r == CL_DEC_VERSION) {
        /* "A bridge ignores messages of another version. It may report them with 0x0002." */
        uint32_t detail = (uint32_t)p[0] | (uint32_t)p[1] << 8;
        b->n.unexpected++;
        emit(b, CL_EV_UNEXPECTED, t, 0, 0, detail, 0);
        send_error(b, CL_ERR_UNEXPECTED, detail, t);
        return;
    }
    if (r != CL_DEC_OK) {
        /* A layout error (an unknown type included): "a frame it could not decode". */
        b->n.bad_frames++;
        b->bad_frame_count++;
        emit(b, CL_EV_BAD_FRAME, t, 0, 0, 0, 0);
        send_error(b, CL_ERR_BAD_FRAME, b->bad_frame_count, t);
        return;
    }
    b->n.frames_ok++;
    switch (m.type) {
    case CL_COMMAND:
        on_command(b, &m.u.command, t);
        break;
    case CL_PING: {
        cl_msg pong;
        emit(b, CL_EV_PING, t, 0, m.u.ping.nonce, 0, 0);
        pong.type = CL_PONG;
        pong.u.pong.nonce = m.u.ping.nonce;
        pong.u.pong.console_t_us = m.u.ping.console_t_us;
        pong.u.pong.bridge_t_us = now(b);
        send_msg(b, &pong);
        b->n.pongs++;
        /* "while it is not armed, sends a Hello right after that Pong" */
        if (!(cl_status(b) & CL_ST_ARMED)) send_hello(b, t);
        break;
    }
    case CL_FAILSAFE:
        on_failsafe(b, &m.u.failsafe, t);
        break;
    default: {
        /* A type meant for the console. */
        uint32_t detail = (uint32_t)p[0] | (uint32_t)p[1] << 8;
        b->n.unexpected++;
        emit(b, CL_EV_UNEXPECTED, t, 0, 0, detail, 0);
        send_error(b, CL_ERR_UNEXPECTED, detail, t);
        break;
    }
    }
}

void cl_rx_bytes(cl_bridge *b, const uint8_t *p, size_t n) {
    uint8_t payload[CL_MAX_RUN];
    size_t i;
    for (i = 0; i < n; i++) {
        int r = cl_rx_push(&b->rx, p[i], payload);
        if (r == CL_RX_NONE) continue;
        on_payload(b, payload, r);
    }
}

void cl_rx_datagram(cl_bridge *b, const uint8_t *d, size_t n) {
    uint8_t payload[CL_MAX_RUN];
    on_payload(b, payload, cl_rx_datagram_frame(d, n, payload));
}

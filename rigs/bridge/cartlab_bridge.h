/* cartlab_bridge.h: a reference bridge for the cartlab console, protocol 1.1.
 *
 * Written from rigs/README.md, "Bridge wire protocol", alone. C99, no allocation, no OS calls,
 * no floating point. A port supplies the hardware layer (cl_hw) and calls:
 *
 *   cl_init()        once, at start-up (sends the start-up 0x00 on a stream, then a Hello);
 *   cl_sample()      at every sampling instant (latches the encoders, runs the braking law,
 *                    sends the Sample, and a Hello about once a second while unarmed);
 *   cl_rx_bytes()    with every byte received on a serial line, or
 *   cl_rx_datagram() with every UDP datagram received from the console;
 *   cl_poll()        often between sampling instants, and at cl_deadline_us() at the latest, so
 *                    that the watchdog trips "at once" (it also runs inside the two calls above).
 *
 * None of these may be called re-entrantly (from an interrupt while another runs): a port with
 * a sampling interrupt either does all the work in it or queues the received bytes for it.
 */
#ifndef CARTLAB_BRIDGE_H
#define CARTLAB_BRIDGE_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define CL_PROTOCOL_VERSION 1u

/* Message types. */
#define CL_HELLO 0x01u
#define CL_SAMPLE 0x02u
#define CL_COMMAND 0x03u
#define CL_PING 0x04u
#define CL_PONG 0x05u
#define CL_ERROR 0x06u
#define CL_FAILSAFE 0x07u
#define CL_FAILSAFE_ACK 0x08u

/* Payload lengths. */
#define CL_HELLO_LEN 16u
#define CL_SAMPLE_LEN(n) (16u + 4u * (unsigned)(n))
#define CL_COMMAND_LEN 11u
#define CL_PING_LEN 14u
#define CL_PONG_LEN 22u
#define CL_ERROR_LEN 8u
#define CL_FAILSAFE_LEN 18u
#define CL_MAX_PAYLOAD 28u /* a Sample of 3 channels */
#define CL_MAX_RUN 33u     /* payload + CRC + COBS overhead, delimiter excluded */
#define CL_MAX_FRAME 34u   /* ... and the delimiter */

/* Sample status bits. */
#define CL_ST_AMP_FAULT 0x01u
#define CL_ST_LIMIT 0x02u
#define CL_ST_WATCHDOG 0x04u
#define CL_ST_ARMED 0x08u
#define CL_ST_FAILSAFE_READY 0x10u
#define CL_ST_BRAKING 0x20u

/* Command flags. */
#define CL_FLAG_ARMED 0x01u
#define CL_FLAG_BRAKE 0x02u

/* Error codes. */
#define CL_ERR_BAD_FRAME 0x0001u
#define CL_ERR_UNEXPECTED 0x0002u
#define CL_ERR_STALE_COMMAND 0x0003u
#define CL_ERR_WATCHDOG 0x0004u
#define CL_ERR_OVERRUN 0x0005u
#define CL_ERR_FAILSAFE_REFUSED 0x0006u

/* ---- codec ---------------------------------------------------------------------------- */

/* CRC-32/ISO-HDLC: cl_crc32("123456789", 9) == 0xCBF43926. */
uint32_t cl_crc32(const uint8_t *p, size_t n);
/* COBS for n <= 253: dst needs n + 1 bytes; returns n + 1. No delimiter written. */
size_t cl_cobs_encode(const uint8_t *src, size_t n, uint8_t *dst);
/* Decodes one run (delimiter excluded) into dst (n bytes of room); -1 if malformed. */
int cl_cobs_decode(const uint8_t *src, size_t n, uint8_t *dst);
/* Frames a payload of n <= CL_MAX_PAYLOAD bytes into f (n + 6 bytes); returns the length. */
size_t cl_frame_encode(const uint8_t *payload, size_t n, uint8_t *f);

typedef struct {
    uint32_t bridge_id, sample_rate_hz, watchdog_us;
    uint8_t channels, dac_bits;
} cl_hello;
typedef struct {
    uint32_t seq;
    uint64_t t_us;
    uint8_t status, channels;
    int32_t counts[3];
} cl_sample_msg;
typedef struct {
    uint32_t seq;
    int32_t dac;
    uint8_t flags;
} cl_command;
typedef struct {
    uint32_t nonce;
    uint64_t console_t_us;
} cl_ping;
typedef struct {
    uint32_t nonce;
    uint64_t console_t_us, bridge_t_us;
} cl_pong;
typedef struct {
    uint16_t code;
    uint32_t detail;
} cl_error;
typedef struct {
    int32_t brake_gain_q16;
    uint32_t brake_limit_dac, v_stop_counts_per_s, brake_max_us;
} cl_failsafe;

typedef struct {
    uint8_t type; /* CL_HELLO ... CL_FAILSAFE_ACK */
    union {
        cl_hello hello;
        cl_sample_msg sample;
        cl_command command;
        cl_ping ping;
        cl_pong pong;
        cl_error error;
        cl_failsafe failsafe; /* Failsafe and FailsafeAck */
    } u;
} cl_msg;

/* Why a payload is not a message. */
#define CL_DEC_OK 0
#define CL_DEC_VERSION (-1) /* another protocol version */
#define CL_DEC_TYPE (-2)    /* unknown type */
#define CL_DEC_LENGTH (-3)  /* wrong length for the type (or too short to hold type and version) */
#define CL_DEC_FIELD (-4)   /* a field out of its range, a reserved bit set */

/* Checks version, type, length and fields, in that order, and fills m. */
int cl_decode_payload(const uint8_t *p, size_t n, cl_msg *m);
/* Writes m's payload into p (CL_MAX_PAYLOAD bytes of room); returns its length, 0 if m is
   not encodable (unknown type, channels out of 1..3). */
size_t cl_encode_payload(const cl_msg *m, uint8_t *p);

/* Serial receiver state: bytes of the run in progress. */
typedef struct {
    uint8_t buf[CL_MAX_RUN];
    size_t len;
    int overlong;
} cl_rx;

#define CL_RX_NONE (-1) /* not the end of a run, or an empty run */
#define CL_RX_BAD (-2)  /* a run dropped: overlong, malformed COBS, too short, CRC */
/* One byte of the stream. At the end of a good frame returns the payload length (payload has
   CL_MAX_RUN bytes of room); else CL_RX_NONE or CL_RX_BAD. */
int cl_rx_push(cl_rx *rx, uint8_t byte, uint8_t *payload);
/* One UDP datagram: the payload length, or CL_RX_BAD. */
int cl_rx_datagram_frame(const uint8_t *d, size_t n, uint8_t *payload);

/* ---- the bridge ----------------------------------------------------------------------- */

/* What the core tells the port about (for its own logging or a test's counters). */
typedef enum {
    CL_EV_COMMAND_APPLIED, /* a = flags, b = seq, c = latest seq − seq (mod 2^32), code = dac written */
    CL_EV_COMMAND_STALE,   /* an armed Command dropped: b = seq, c = latest seq − seq */
    CL_EV_WATCHDOG_TRIP,   /* c = µs since the last applied Command (or start-up) */
    CL_EV_BRAKE_START,     /* a = 1 if from a trip, 2 if from a brake Command; code = first code */
    CL_EV_BRAKE_END,       /* a = 1: |v| <= v_stop, 2: brake_max_us, 3: an armed Command */
    CL_EV_FAILSAFE_HELD,   /* a valid Failsafe stored and acknowledged */
    CL_EV_FAILSAFE_REFUSED,/* c = offset of the first field refused */
    CL_EV_BAD_FRAME,
    CL_EV_UNEXPECTED,      /* c = type | version << 8 */
    CL_EV_PING
} cl_event_kind;

typedef struct {
    cl_event_kind kind;
    uint64_t t_us;
    uint32_t a, b, c;
    int32_t code;
} cl_event;

/* The hardware layer: what a port writes for its board. All functions are called from the
   core's calls only. */
typedef struct {
    void *ctx;
    /* Latch every encoder channel now (counts[0..channels-1]). */
    void (*read_encoders)(void *ctx, int32_t *counts, uint8_t channels);
    /* Status bits 0 (amplifier fault) and 1 (limit switch) as read now; may be NULL. */
    uint8_t (*read_status)(void *ctx);
    /* Write a DAC code (already within the DAC's range); 0 is 0 V. */
    void (*write_dac)(void *ctx, int32_t code);
    /* Monotonic microseconds, any origin; must not go backwards. */
    uint64_t (*now_us)(void *ctx);
    /* Hand one whole frame to the line (serial: its bytes; UDP: one datagram). Must not wait:
       returns 0 if taken, nonzero if dropped. `type` is the message type, for the port's
       own bookkeeping only. */
    int (*send)(void *ctx, uint8_t type, const uint8_t *frame, size_t len);
    /* Optional (may be NULL): told of what happened. */
    void (*event)(void *ctx, const cl_event *ev);
} cl_hw;

typedef struct {
    uint32_t bridge_id;
    uint32_t sample_rate_hz; /* >= 1 */
    uint32_t watchdog_us;    /* >= 1 */
    uint8_t channels;        /* 1 to 3 */
    uint8_t dac_bits;        /* 2 to 32 */
    uint8_t stream;          /* 1: serial byte stream (sends the start-up 0x00); 0: datagrams */
    uint32_t error_interval_us; /* least time between two Errors of the same code 1/2/3/5 (0: no limit) */
} cl_config;

typedef struct {
    uint64_t samples, hellos, pongs, failsafe_acks, errors_sent, tx_dropped;
    uint64_t frames_ok, bad_frames, unexpected;
    uint64_t commands, commands_applied, commands_stale, armed_applied, unarmed_applied;
    uint64_t unarmed_not_current; /* unarmed Commands applied whose seq was not current */
    uint64_t watchdog_trips, brake_episodes, failsafes_held, failsafes_refused;
    uint64_t overruns;
    uint64_t rtt_last_us; /* Sample sent -> its Command arrived, the last one measured */
} cl_counters;

typedef struct {
    cl_config cfg;
    cl_hw hw;
    cl_rx rx;
    uint32_t next_seq;
    int have_sample;
    uint32_t latest_seq;
    uint64_t latest_t_us, prev_t_us;
    int32_t counts[3];
    int32_t prev_count0;
    uint32_t latched; /* sampling instants so far (saturating at 2) */
    int armed;        /* the last applied Command was armed, and no trip or braking since */
    int tripped;
    int32_t dac;      /* code on the DAC now */
    int have_applied;          /* an armed Command has been applied */
    uint32_t last_applied_seq; /* ... and this was its seq (the "no older" mark) */
    uint64_t last_applied_us;  /* the last applied Command, armed or not (the watchdog) */
    uint64_t wd_deadline_us;
    int fs_held;
    cl_failsafe fs;
    int braking;
    uint64_t brake_start_us;
    uint64_t next_hello_us;
    uint32_t bad_frame_count;
    uint64_t last_error_us[6];
    int error_sent_once[6];
    cl_counters n;
} cl_bridge;

void cl_init(cl_bridge *b, const cl_config *cfg, const cl_hw *hw);
void cl_sample(cl_bridge *b);
void cl_rx_bytes(cl_bridge *b, const uint8_t *p, size_t n);
void cl_rx_datagram(cl_bridge *b, const uint8_t *d, size_t n);
void cl_poll(cl_bridge *b);
/* Reports `missed` sampling instants that the port could not serve (Error 0x0005). */
void cl_overrun(cl_bridge *b, uint32_t missed);
/* The bridge time at which cl_poll must run next for the watchdog (UINT64_MAX: none). */
uint64_t cl_deadline_us(const cl_bridge *b);
/* Status bits as the next Sample would carry them (bits 0-1 excluded). */
uint8_t cl_status(const cl_bridge *b);

#ifdef __cplusplus
}
#endif

#endif

/* selftest.c: the core's codec against the worked examples of rigs/README.md ("Framing",
 * "CRC-32", "COBS"), and its receivers against a few damaged frames. Exits 0 when all pass.
 *
 *   cc -std=c99 -Wall -Wextra -Werror -O2 -o selftest selftest.c cartlab_bridge.c && ./selftest
 */
#include <stdio.h>
#include <string.h>

#include "cartlab_bridge.h"

static int failures;
#define CHECK(cond)                                                                                \
    do {                                                                                           \
        if (!(cond)) {                                                                             \
            fprintf(stderr, "selftest: %s:%d: %s\n", __FILE__, __LINE__, #cond);                   \
            failures++;                                                                            \
        }                                                                                          \
    } while (0)

static int frame_is(const cl_msg *m, const uint8_t *want, size_t n) {
    uint8_t p[CL_MAX_PAYLOAD], f[CL_MAX_FRAME];
    size_t pn = cl_encode_payload(m, p), fn = cl_frame_encode(p, pn, f);
    return fn == n && memcmp(f, want, n) == 0;
}

int main(void) {
    static const uint8_t sample_frame[] = {0x05, 0x02, 0x01, 0xE8, 0x03, 0x01, 0x04, 0x40, 0x42, 0x0F,
                                           0x01, 0x01, 0x01, 0x01, 0x05, 0x08, 0x02, 0xDA, 0x08, 0x01,
                                           0x09, 0xFF, 0xFF, 0xFF, 0xFF, 0x98, 0x36, 0x5D, 0xD4, 0x00};
    static const uint8_t command_frame[] = {0x05, 0x03, 0x01, 0xE8, 0x03, 0x01, 0x0A, 0x2E, 0xFB,
                                            0xFF, 0xFF, 0x01, 0x09, 0x61, 0xEB, 0x67, 0x00};
    static const uint8_t hello_frame[] = {0x05, 0x01, 0x01, 0x57, 0xCA, 0x01, 0x03, 0xE8, 0x03, 0x01, 0x05,
                                          0x02, 0x10, 0xB8, 0x0B, 0x01, 0x05, 0xB6, 0x7C, 0x55, 0x7A, 0x00};
    cl_msg m;
    uint8_t payload[CL_MAX_RUN], enc[8], dec[8];
    cl_rx rx;
    size_t i;
    int r = CL_RX_NONE;

    CHECK(cl_crc32((const uint8_t *)"123456789", 9) == 0xCBF43926u);

    /* COBS examples */
    {
        static const uint8_t a[] = {0x11, 0x22, 0x00, 0x33}, ae[] = {0x03, 0x11, 0x22, 0x02, 0x33};
        static const uint8_t b[] = {0x00}, be[] = {0x01, 0x01};
        static const uint8_t c[] = {0x11, 0x00, 0x00, 0x00}, ce[] = {0x02, 0x11, 0x01, 0x01, 0x01};
        CHECK(cl_cobs_encode(a, 4, enc) == 5 && memcmp(enc, ae, 5) == 0);
        CHECK(cl_cobs_decode(ae, 5, dec) == 4 && memcmp(dec, a, 4) == 0);
        CHECK(cl_cobs_encode(b, 1, enc) == 2 && memcmp(enc, be, 2) == 0);
        CHECK(cl_cobs_decode(be, 2, dec) == 1 && dec[0] == 0);
        CHECK(cl_cobs_encode(c, 4, enc) == 5 && memcmp(enc, ce, 5) == 0);
        CHECK(cl_cobs_decode(ce, 5, dec) == 4 && memcmp(dec, c, 4) == 0);
    }

    /* The worked examples, encoded ... */
    m.type = CL_SAMPLE;
    m.u.sample.seq = 1000;
    m.u.sample.t_us = 1000000;
    m.u.sample.status = CL_ST_ARMED;
    m.u.sample.channels = 2;
    m.u.sample.counts[0] = 2266;
    m.u.sample.counts[1] = -1;
    m.u.sample.counts[2] = 0;
    CHECK(frame_is(&m, sample_frame, sizeof sample_frame));
    m.type = CL_COMMAND;
    m.u.command.seq = 1000;
    m.u.command.dac = -1234;
    m.u.command.flags = CL_FLAG_ARMED;
    CHECK(frame_is(&m, command_frame, sizeof command_frame));
    m.type = CL_HELLO;
    m.u.hello.bridge_id = 0xCA57;
    m.u.hello.sample_rate_hz = 1000;
    m.u.hello.channels = 2;
    m.u.hello.dac_bits = 16;
    m.u.hello.watchdog_us = 3000;
    CHECK(frame_is(&m, hello_frame, sizeof hello_frame));

    /* ... and decoded from a stream and from a datagram. */
    memset(&rx, 0, sizeof rx);
    for (i = 0; i < sizeof command_frame; i++) r = cl_rx_push(&rx, command_frame[i], payload);
    CHECK(r == 11);
    CHECK(cl_decode_payload(payload, 11, &m) == CL_DEC_OK && m.type == CL_COMMAND && m.u.command.seq == 1000 &&
          m.u.command.dac == -1234 && m.u.command.flags == CL_FLAG_ARMED);
    CHECK(cl_rx_datagram_frame(sample_frame, sizeof sample_frame, payload) == 24);
    CHECK(cl_decode_payload(payload, 24, &m) == CL_DEC_OK && m.u.sample.counts[1] == -1);

    /* Every one-byte corruption of a frame's data or code bytes (to a non-zero value) is
       detected; so is a missing delimiter on UDP, and an overlong run. */
    {
        uint8_t f[sizeof command_frame];
        unsigned v;
        for (i = 0; i + 1 < sizeof command_frame; i++)
            for (v = 1; v < 256; v++) {
                if (v == command_frame[i]) continue;
                memcpy(f, command_frame, sizeof f);
                f[i] = (uint8_t)v;
                r = cl_rx_datagram_frame(f, sizeof f, payload);
                CHECK(r == CL_RX_BAD || cl_decode_payload(payload, (size_t)r, &m) != CL_DEC_OK);
            }
        CHECK(cl_rx_datagram_frame(command_frame, sizeof command_frame - 1, payload) == CL_RX_BAD);
        memset(&rx, 0, sizeof rx);
        for (i = 0; i < 40; i++) CHECK(cl_rx_push(&rx, 0x11, payload) == CL_RX_NONE);
        CHECK(cl_rx_push(&rx, 0x00, payload) == CL_RX_BAD);
        CHECK(cl_rx_push(&rx, 0x00, payload) == CL_RX_NONE); /* empty run: silent */
        for (i = 0; i < sizeof command_frame; i++) r = cl_rx_push(&rx, command_frame[i], payload);
        CHECK(r == 11); /* back in step */
    }

    /* Layout checks: brake with armed, reserved flag bits, another version, unknown type. */
    {
        uint8_t p[11] = {0x03, 0x01, 0, 0, 0, 0, 0, 0, 0, 0, 0x03};
        CHECK(cl_decode_payload(p, 11, &m) == CL_DEC_FIELD);
        p[10] = 0x04;
        CHECK(cl_decode_payload(p, 11, &m) == CL_DEC_FIELD);
        p[10] = 0x02;
        CHECK(cl_decode_payload(p, 11, &m) == CL_DEC_OK && m.u.command.flags == CL_FLAG_BRAKE);
        p[1] = 2;
        CHECK(cl_decode_payload(p, 11, &m) == CL_DEC_VERSION);
        p[1] = 1;
        p[0] = 0x09;
        CHECK(cl_decode_payload(p, 11, &m) == CL_DEC_TYPE);
        p[0] = 0x03;
        CHECK(cl_decode_payload(p, 10, &m) == CL_DEC_LENGTH);
    }

    if (failures) {
        fprintf(stderr, "selftest: %d failures\n", failures);
        return 1;
    }
    printf("selftest: all passed\n");
    return 0;
}

/* qbilateral-rt: the two-process link -- addresses, key, transmitter / receiver / watchdog
 * setup, the non-blocking UDP socket, sending this side's frame, and draining the socket
 * (source-address check, kernel or clock receive timestamps for the latency histogram). */
#define _GNU_SOURCE
#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <netdb.h>
#include <netinet/in.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <sys/stat.h>
#include <sys/types.h>
#include <sys/ioctl.h>
#include <time.h>
#include <unistd.h>

#include "qbilateral/link.h"
#include "rt.h"

/* the key buffer holds the longest key the rules allow */
typedef char qb_rt_key_buffer_fits[(sizeof ((qb_rt_runner *)0)->key == QB_LINK_MAX_KEY_LEN) ? 1 : -1];

/* Receive buffer [bytes, as asked of SO_RCVBUF; Linux doubles it for its bookkeeping and
 * charges each datagram its buffer's true size, ~1 KiB for a 44..52-byte frame on loopback
 * or Ethernet].  32 KiB: room for ~64 frames, i.e. 4 periods' receive budget and ~13 ms of
 * the peer's frames at 5 kHz.  Deliberately small: anything older than a few periods is
 * useless to a control loop (and dropped as stale or out of order anyway), so a longer
 * queue would only store work a flood made; the kernel drops the excess instead, counted
 * in kernel_drops, at no cost to the loop. */
#define QB_RT_LINK_RCVBUF 32768

static int parse_hostport(const char *s, struct sockaddr_in *out)
{
    char host[256];
    const char *colon = strrchr(s, ':');
    struct addrinfo hints, *res = NULL;
    long port;
    char *e;
    if (colon == NULL || (size_t)(colon - s) >= sizeof host || colon == s)
        return -1;
    memcpy(host, s, (size_t)(colon - s));
    host[colon - s] = '\0';
    port = strtol(colon + 1, &e, 10);
    if (*e != '\0' || e == colon + 1 || port < 0 || port > 65535)
        return -1;
    memset(&hints, 0, sizeof hints);
    hints.ai_family = AF_INET;
    hints.ai_socktype = SOCK_DGRAM;
    if (getaddrinfo(host, NULL, &hints, &res) != 0 || res == NULL)
        return -1;
    memcpy(out, res->ai_addr, sizeof *out);
    out->sin_port = htons((uint16_t)port);
    freeaddrinfo(res);
    return 0;
}

static void wd_log(void *ctx, const qb_wd_event *ev)
{
    qb_rt_runner *r = (qb_rt_runner *)ctx;
    if (r->n_events < QB_RT_MAX_EVENTS) {
        qb_rt_event *e = &r->events[r->n_events++];
        e->t_ns = ev->t_ns;
        e->t_rel_ns = ev->t_ns - r->t_start;
        e->event = ev->event;
        e->since_good_ns = ev->since_good_ns;
        e->good_frames = ev->good_frames;
        e->step = r->step_index;
    } else {
        r->events_lost++;
    }
    if (ev->event == QB_WD_EV_RESUMED)
        r->resumed = 1;
    if (ev->event == QB_WD_EV_TIMEOUT)
        qb_rt_say("qbilateral-rt[%s]: t=%.4f s: SAFE (%s): no good frame for %.3f ms", qb_rt_role_name(r->opt.role),
            (ev->t_ns - r->t_start) * 1e-9, r->opt.safe_hold ? "hold" : "zero torque", ev->since_good_ns * 1e-6);
    else
        qb_rt_say("qbilateral-rt[%s]: t=%.4f s: RUNNING after %llu good frames", qb_rt_role_name(r->opt.role),
            (ev->t_ns - r->t_start) * 1e-9, (unsigned long long)ev->good_frames);
}

/* The key file, OpenSSH-like: a regular file, not readable or writable by group or others,
 * 16..1024 bytes, passing qb_link_key_check (link.h, KEY RULES); anything else is refused
 * with one line naming --key-file, the path and the rule.  (options.c refuses --insecure
 * together with --key-file.) */
static int load_key(qb_rt_runner *r)
{
    const char *path = r->opt.key_path;
    struct stat st;
    size_t n = 0, detail;
    int fd, rule;
    if (path == NULL) {
        static const char insecure_key[] = "qbilateral-rt insecure key (publicly known)";
        r->key_len = sizeof insecure_key - 1;
        memcpy(r->key, insecure_key, r->key_len);
        qb_rt_say("qbilateral-rt: WARNING: --insecure: the link key is publicly known; anyone who can send to "
            "%s can forge frames", r->opt.bind);
        return 0;
    }
    /* O_NONBLOCK: opening a FIFO must not wait for a writer; the type is checked next */
    fd = open(path, O_RDONLY | O_NONBLOCK | O_NOCTTY);
    if (fd < 0) {
        qb_rt_say("qbilateral-rt: error: --key-file %s: cannot open: %s", path, strerror(errno));
        return -1;
    }
    if (fstat(fd, &st) != 0) {
        qb_rt_say("qbilateral-rt: error: --key-file %s: cannot stat: %s", path, strerror(errno));
        close(fd);
        return -1;
    }
    if (!S_ISREG(st.st_mode)) {
        qb_rt_say("qbilateral-rt: error: --key-file %s: not a regular file (%s); a key is a file of 16..%d bytes",
            path, S_ISDIR(st.st_mode) ? "a directory" : S_ISFIFO(st.st_mode) ? "a FIFO" : S_ISCHR(st.st_mode) ?
            "a character device" : S_ISBLK(st.st_mode) ? "a block device" : S_ISSOCK(st.st_mode) ? "a socket" :
            "not a file", QB_LINK_MAX_KEY_LEN);
        close(fd);
        return -1;
    }
    if ((st.st_mode & 077) != 0) {
        qb_rt_say("qbilateral-rt: error: --key-file %s: mode %04o: readable or writable by group or others "
            "(must be 0600 or stricter: chmod 600 %s)", path, (unsigned)(st.st_mode & 07777), path);
        close(fd);
        return -1;
    }
    for (;;) { /* up to one byte more than the largest key, to tell "too long" */
        ssize_t k = read(fd, r->key + n, sizeof r->key - n);
        if (k < 0 && errno == EINTR)
            continue;
        if (k < 0) {
            qb_rt_say("qbilateral-rt: error: --key-file %s: cannot read: %s", path, strerror(errno));
            close(fd);
            return -1;
        }
        if (k == 0)
            break;
        n += (size_t)k;
        if (n == sizeof r->key) {
            uint8_t extra;
            if (read(fd, &extra, 1) > 0) {
                qb_rt_say("qbilateral-rt: error: --key-file %s: longer than %d bytes; a key needs at least %d and "
                    "at most %d bytes", path, QB_LINK_MAX_KEY_LEN, QB_LINK_MIN_KEY_LEN, QB_LINK_MAX_KEY_LEN);
                close(fd);
                return -1;
            }
            break;
        }
    }
    close(fd);
    rule = qb_link_key_check(r->key, n, &detail);
    if (rule == QB_LINK_KEY_SIZE)
        qb_rt_say("qbilateral-rt: error: --key-file %s: %zu bytes; a key needs at least %d and at most %d bytes", path, n,
            QB_LINK_MIN_KEY_LEN, QB_LINK_MAX_KEY_LEN);
    else if (rule == QB_LINK_KEY_FEW_VALUES)
        qb_rt_say("qbilateral-rt: error: --key-file %s: low-entropy key: %zu distinct byte values, at least %d "
            "needed (make one with: head -c 32 /dev/urandom)", path, detail, QB_LINK_MIN_KEY_DISTINCT);
    else if (rule == QB_LINK_KEY_PATTERN)
        qb_rt_say("qbilateral-rt: error: --key-file %s: low-entropy key: a pattern (the steps between its bytes "
            "repeat every %zu bytes; make one with: head -c 32 /dev/urandom)", path, detail);
    if (rule != QB_LINK_KEY_OK) {
        memset(r->key, 0, sizeof r->key);
        return -1;
    }
    r->key_len = n;
    return 0;
}

int qb_rt_link_setup(qb_rt_runner *r)
{
    qb_link_config cfg;
    qb_wd_config wc;
    int one = 1, i;
    const int remote_acc = r->own == QB_LINK_MASTER ? QB_Z_ACC_S : QB_Z_ACC_M;
    if (parse_hostport(r->opt.bind, &r->bind_addr) != 0) {
        qb_rt_say("qbilateral-rt: error: --bind %s: not HOST:PORT (IPv4)", r->opt.bind);
        return EXIT_USAGE;
    }
    if (parse_hostport(r->opt.peer, &r->peer_addr) != 0 || r->peer_addr.sin_port == 0) {
        qb_rt_say("qbilateral-rt: error: --peer %s: not HOST:PORT (IPv4, port > 0)", r->opt.peer);
        return EXIT_USAGE;
    }
    if (load_key(r) != 0)
        return EXIT_USAGE;
    r->uses_remote_acc = 0;
    for (i = 0; i < r->coef.n_in; ++i)
        if (r->coef.L[i * QB_Z_N + remote_acc] != 0.0)
            r->uses_remote_acc = 1;
    /* the payload is what the peer's controller needs: position; position and acceleration
     * (divided presets); position and force estimate (role_layout 4ch-side) */
    r->n_payload = (r->uses_remote_acc || r->coef.layout == QB_LAYOUT_4CH_SIDE) ? 2 : 1;
    memset(&cfg, 0, sizeof cfg);
    cfg.key = r->key;
    cfg.key_len = r->key_len;
    cfg.n_payload = r->n_payload;
    cfg.sender = r->own;
    if (qb_link_tx_init(&r->tx, &cfg, (uint64_t)qb_rt_now_ns(CLOCK_REALTIME)) != 0) {
        qb_rt_say("qbilateral-rt: error: link transmitter refused its configuration");
        return EXIT_LINK;
    }
    cfg.sender = r->peer_id;
    cfg.max_age_ns = (int64_t)llround(r->opt.max_age_s * 1e9);
    cfg.max_lead_ns = (int64_t)llround(r->opt.max_lead_s * 1e9);
    if (qb_link_rx_init(&r->rx, &cfg) != 0) {
        qb_rt_say("qbilateral-rt: error: link receiver refused its configuration");
        return EXIT_LINK;
    }
    memset(&wc, 0, sizeof wc);
    wc.timeout_ns = (int64_t)llround(r->opt.wd_timeout_s * 1e9);
    wc.resume_count = r->opt.resume_count;
    wc.safe_action = r->opt.safe_hold ? QB_WD_SAFE_HOLD : QB_WD_SAFE_ZERO_TORQUE;
    wc.ramp_ns = (int64_t)llround(r->opt.resume_ramp_s * 1e9);
    wc.log = wd_log;
    wc.log_ctx = r;
    if (qb_wd_init(&r->wd, &wc, qb_rt_now_ns(CLOCK_MONOTONIC)) != 0) {
        qb_rt_say("qbilateral-rt: error: watchdog refused its configuration");
        return EXIT_LINK;
    }
    r->sock = socket(AF_INET, SOCK_DGRAM, 0);
    if (r->sock < 0) {
        qb_rt_say("qbilateral-rt: error: socket: %s", strerror(errno));
        return EXIT_LINK;
    }
    if (fcntl(r->sock, F_SETFL, fcntl(r->sock, F_GETFL) | O_NONBLOCK) != 0) {
        qb_rt_say("qbilateral-rt: error: O_NONBLOCK: %s", strerror(errno));
        return EXIT_LINK;
    }
    {
        const int rcvbuf = QB_RT_LINK_RCVBUF;
        if (setsockopt(r->sock, SOL_SOCKET, SO_RCVBUF, &rcvbuf, sizeof rcvbuf) != 0)
            qb_rt_say("qbilateral-rt: WARNING: SO_RCVBUF %d: %s (the system default is used)", rcvbuf,
                strerror(errno));
    }
#ifdef SO_TIMESTAMPNS
    r->have_kernel_ts = setsockopt(r->sock, SOL_SOCKET, SO_TIMESTAMPNS, &one, sizeof one) == 0;
#endif
#ifdef SO_RXQ_OVFL
    if (setsockopt(r->sock, SOL_SOCKET, SO_RXQ_OVFL, &one, sizeof one) != 0)
        qb_rt_say("qbilateral-rt: WARNING: SO_RXQ_OVFL: %s: kernel drops are not counted (kernel_drops stays 0)",
            strerror(errno));
#else
    qb_rt_say("qbilateral-rt: WARNING: no SO_RXQ_OVFL on this system: kernel drops are not counted (kernel_drops "
        "stays 0)");
#endif
    (void)one;
    if (bind(r->sock, (struct sockaddr *)&r->bind_addr, sizeof r->bind_addr) != 0) {
        qb_rt_say("qbilateral-rt: error: bind %s: %s", r->opt.bind, strerror(errno));
        return EXIT_LINK;
    }
    r->link = 1;
    return 0;
}

/* r->drain_cut_rt: the CLOCK_REALTIME time at which the last drain stopped on its budget, 0
 * when the last drain emptied the socket (0 is never a real time here, so a zero-initialized
 * runner starts right). */

/* At most QB_LINK_RX_BUDGET datagrams (link.h, RECEIVE BUDGET); the rest wait for the next
 * period.  frames_deferred counts each datagram that is read in a later period than one
 * whose drain stopped on the budget while it was already waiting: its kernel receive
 * time (SO_TIMESTAMPNS) is before that stop.  kernel_drops follows the socket's
 * SO_RXQ_OVFL counter (a uint32 the kernel sends with each datagram; its increments are
 * summed, so a wrap is harmless).  Only an accepted frame reaches the watchdog. */
void qb_rt_link_drain(qb_rt_runner *r, int64_t mono)
{
    int handled;
    for (handled = 0; handled < QB_LINK_RX_BUDGET; ++handled) {
        uint8_t buf[2048];
        union { /* aligned for the cmsg headers */
            char bytes[256];
            struct cmsghdr align;
        } ctrl;
        struct sockaddr_in src;
        struct iovec iov;
        struct msghdr mh;
        struct cmsghdr *cm;
        qb_link_frame fr;
        ssize_t n;
        int64_t rx_rt = -1, rt;
        int res;
        iov.iov_base = buf;
        iov.iov_len = sizeof buf;
        memset(&mh, 0, sizeof mh);
        mh.msg_name = &src;
        mh.msg_namelen = sizeof src;
        mh.msg_iov = &iov;
        mh.msg_iovlen = 1;
        mh.msg_control = ctrl.bytes;
        mh.msg_controllen = sizeof ctrl.bytes;
        n = recvmsg(r->sock, &mh, MSG_TRUNC);
        if (n < 0) {
            if (errno == EINTR)
                continue; /* try again; the retry counts against the budget, so a signal storm
                             cannot keep the loop here */
            if (errno != EAGAIN && errno != EWOULDBLOCK)
                r->recv_errors++;
            r->drain_cut_rt = 0; /* the socket is empty: nothing waits */
            return;
        }
        r->frames_received++;
        for (cm = CMSG_FIRSTHDR(&mh); cm != NULL; cm = CMSG_NXTHDR(&mh, cm)) {
            if (cm->cmsg_level != SOL_SOCKET)
                continue;
#ifdef SO_TIMESTAMPNS
            if (cm->cmsg_type == SCM_TIMESTAMPNS) {
                struct timespec ts;
                memcpy(&ts, CMSG_DATA(cm), sizeof ts);
                rx_rt = (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
            }
#endif
#ifdef SO_RXQ_OVFL
            if (cm->cmsg_type == SO_RXQ_OVFL) {
                uint32_t ovfl;
                memcpy(&ovfl, CMSG_DATA(cm), sizeof ovfl);
                r->kernel_drops += (uint32_t)(ovfl - (uint32_t)r->kernel_drops);
            }
#endif
        }
        rt = qb_rt_now_ns(CLOCK_REALTIME);
        /* without a kernel time, every datagram read after a budget stop counts as deferred */
        if (r->drain_cut_rt != 0 && (rx_rt < 0 || rx_rt <= r->drain_cut_rt))
            r->frames_deferred++;
        if (rx_rt < 0)
            rx_rt = rt;
        if (mh.msg_namelen < sizeof src || src.sin_family != AF_INET ||
            src.sin_addr.s_addr != r->peer_addr.sin_addr.s_addr || src.sin_port != r->peer_addr.sin_port) {
            r->wrong_source++; /* not the link's: neither the acceptor nor the watchdog sees it */
            continue;
        }
        res = qb_link_accept(&r->rx, buf, (size_t)n > sizeof buf ? sizeof buf : (size_t)n, rt, &fr);
        if (res == QB_LINK_ACCEPTED) {
            int i;
            (void)qb_wd_frame(&r->wd, 1, mono); /* a rejected frame changes nothing (link.h) */
            for (i = 0; i < r->n_payload; ++i) {
                r->remote[i] = fr.payload[i];
                if (fabs(fr.payload[i]) > r->max_abs_remote && i == 0)
                    r->max_abs_remote = fabs(fr.payload[i]);
                if (fabs(fr.payload[i]) > r->max_abs_remote_f && i == 1)
                    r->max_abs_remote_f = fabs(fr.payload[i]);
            }
            r->remote_send_ns = fr.send_ns;
            r->remote_seq = fr.seq;
            r->have_remote = 1;
            qb_hist_add(&r->latency, rx_rt - fr.send_ns);
        }
    }
    /* the budget is spent: whatever is still queued waits for the next period */
    r->drain_cut_rt = qb_rt_now_ns(CLOCK_REALTIME);
}

void qb_rt_link_send(qb_rt_runner *r, const qb_hw_sample *s, double force)
{
    uint8_t buf[QB_LINK_MAX_FRAME_LEN];
    double payload[QB_LINK_MAX_PAYLOAD];
    const int i = r->own; /* QB_LINK_MASTER == QB_HW_MASTER */
    int len;
    payload[0] = s->th[i];
    payload[1] = r->coef.layout == QB_LAYOUT_4CH_SIDE ? force : s->acc[i];
    len = qb_link_encode(&r->tx, qb_rt_now_ns(CLOCK_REALTIME), payload, buf, sizeof buf);
    if (len < 0) {
        r->send_errors++;
        return;
    }
    if (sendto(r->sock, buf, (size_t)len, 0, (struct sockaddr *)&r->peer_addr, sizeof r->peer_addr) == len)
        r->frames_sent++;
    else
        r->send_errors++;
}

/*
 * An Arduino Uno in simavr for the hardware-in-the-loop tests: the firmware's UART0 on a pty,
 * its pins driven and watched from a line protocol on stdin/stdout.
 *
 *   uno FIRMWARE.elf
 *
 * prints "pty /dev/pts/N" once the chip runs, then answers one line per command:
 *
 *   pin P L            drive Arduino pin P (0-19; 14-19 are A0-A5) to level L (0/1; -1 stops
 *                      holding it there, though simavr keeps the pin's last level)
 *   adc C MV           put MV millivolts on analog input C (0-5)
 *   follow C P MV      analog input C follows pin P's PWM duty: MV at 100 % (0: stop)
 *   watch S D          count pulses on step pin S with direction pin D (default 2 3)
 *   stat               "stat t=SIM_S wall=WALL_S fwd=N rev=N dir=L"
 *   pulses             "pulses N t:d ..." each step pulse since the last call, sim µs and dir
 *   pwm P              "pwm P duty=D ocr=O com=C level=L" (Timer0/1/2 PWM pins 3,5,6,9,10,11)
 *   level P            "level P L": the pin's output level
 *   reset              reset the chip (what DTR does on a real Uno)
 *   quit
 *
 * The chip is never let run ahead of the wall clock; it may fall behind (simavr runs a 16 MHz
 * ATmega328P at about 0.2-0.8 of real time), which `stat` shows.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <pty.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include <simavr/avr_adc.h>
#include <simavr/avr_ioport.h>
#include <simavr/avr_uart.h>
#include <simavr/sim_avr.h>
#include <simavr/sim_elf.h>
#include <simavr/sim_irq.h>

#define F_CPU 16000000UL
#define MAX_PULSES 200000

static avr_t *avr;
static int master = -1;
static int xon = 1;
static uint8_t inbuf[4096];
static size_t in_len = 0, in_done = 0;

static int step_pin = 2, dir_pin = 3;
static int levels[20];
static long fwd = 0, rev = 0;
static uint64_t pulse_t[MAX_PULSES];
static int8_t pulse_d[MAX_PULSES];
static long n_pulses = 0;

/* levels the tests drive onto pins: a wire holds its level whatever the pin's mode was */
static int driven[20];
/* PINx, DDRx data addresses of ports D, B, C */
static const int PIN_ADDR[3] = {0x29, 0x23, 0x26}, DDR_ADDR[3] = {0x2A, 0x24, 0x27};

static int follow_adc = -1, follow_pin = -1, follow_mv = 0, follow_last = -1;

static double wall0;

static double wall(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static double sim_s(void) { return (double)avr->cycle / F_CPU; }

static char port_of(int pin, int *bit)
{
    if (pin < 8) { *bit = pin; return 'D'; }
    if (pin < 14) { *bit = pin - 8; return 'B'; }
    *bit = pin - 14;
    return 'C';
}

static void on_uart_out(struct avr_irq_t *irq, uint32_t value, void *param)
{
    uint8_t b = value;
    /* the host may not be reading: bytes are dropped, as on a serial line */
    if (master >= 0 && write(master, &b, 1) < 0 && errno != EAGAIN) {
        /* nobody has the port open */
    }
}

static void on_xon(struct avr_irq_t *irq, uint32_t value, void *param) { xon = 1; }
static void on_xoff(struct avr_irq_t *irq, uint32_t value, void *param) { xon = 0; }

static void on_pin(struct avr_irq_t *irq, uint32_t value, void *param)
{
    int pin = (int)(intptr_t)param;
    int was = levels[pin];
    levels[pin] = value ? 1 : 0;
    if (pin == step_pin && !was && levels[pin]) {
        int d = levels[dir_pin];
        if (d) fwd++; else rev++;
        if (n_pulses < MAX_PULSES) {
            pulse_t[n_pulses] = avr->cycle;
            pulse_d[n_pulses] = d;
            n_pulses++;
        }
    }
}

/* Timer compare register, its COM bit and the PORT bit of each PWM pin (data addresses) */
struct pwm_map { int pin, ocr, tccr, com_bit; };
static const struct pwm_map PWM[] = {
    {3, 0xB4, 0xB0, 5}, {5, 0x48, 0x44, 5}, {6, 0x47, 0x44, 7},
    {9, 0x88, 0x80, 7}, {10, 0x8A, 0x80, 5}, {11, 0xB3, 0xB0, 7},
};

static int pwm_read(int pin, int *ocr, int *com, int *level)
{
    for (size_t i = 0; i < sizeof PWM / sizeof PWM[0]; i++) {
        if (PWM[i].pin != pin) continue;
        *ocr = avr->data[PWM[i].ocr];
        *com = (avr->data[PWM[i].tccr] >> PWM[i].com_bit) & 1;
        *level = levels[pin];
        return 1;
    }
    return 0;
}

static double pwm_duty(int pin)
{
    int ocr, com, level;
    if (!pwm_read(pin, &ocr, &com, &level)) return 0.0;
    /* analogWrite: 0 and 255 are plain digital levels, COM off */
    return com ? ocr / 255.0 : (double)level;
}

static void drive(int pin, int level)
{
    int bit;
    char port = port_of(pin, &bit);
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit), level);
}

static void hold_driven(void)
{
    for (int pin = 0; pin < 20; pin++) {
        if (driven[pin] < 0) continue;
        int bit;
        char port = port_of(pin, &bit);
        int k = port == 'D' ? 0 : port == 'B' ? 1 : 2;
        int is_input = !((avr->data[DDR_ADDR[k]] >> bit) & 1);
        int reads = (avr->data[PIN_ADDR[k]] >> bit) & 1;
        if (is_input && reads != driven[pin]) drive(pin, driven[pin]);
    }
}

static void set_adc(int ch, int mv)
{
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_ADC_GETIRQ, ADC_IRQ_ADC0 + ch), mv);
}

static void command(char *line)
{
    char cmd[16];
    int a = 0, b = 0, c = 0;
    int n = sscanf(line, "%15s %d %d %d", cmd, &a, &b, &c);
    if (n < 1) return;
    if (!strcmp(cmd, "pin") && n == 3 && a >= 0 && a < 20) {
        driven[a] = b < 0 ? -1 : b ? 1 : 0;
        if (driven[a] >= 0) drive(a, driven[a]);
        printf("ok\n");
    } else if (!strcmp(cmd, "adc") && n == 3 && a >= 0 && a < 6) {
        set_adc(a, b);
        printf("ok\n");
    } else if (!strcmp(cmd, "follow") && n == 4) {
        follow_adc = b > 0 || c > 0 ? a : -1;
        follow_pin = b;
        follow_mv = c;
        follow_last = -1;
        printf("ok\n");
    } else if (!strcmp(cmd, "watch") && n == 3) {
        step_pin = a;
        dir_pin = b;
        fwd = rev = n_pulses = 0;
        printf("ok\n");
    } else if (!strcmp(cmd, "stat")) {
        printf("stat t=%.6f wall=%.6f fwd=%ld rev=%ld dir=%d\n", sim_s(), wall() - wall0, fwd,
               rev, levels[dir_pin]);
    } else if (!strcmp(cmd, "pulses")) {
        printf("pulses %ld", n_pulses);
        for (long i = 0; i < n_pulses; i++)
            printf(" %.1f:%d", pulse_t[i] * 1e6 / F_CPU, pulse_d[i]);
        printf("\n");
        n_pulses = 0;
    } else if (!strcmp(cmd, "pwm") && n == 2) {
        int ocr, com, level;
        if (pwm_read(a, &ocr, &com, &level))
            printf("pwm %d duty=%.6f ocr=%d com=%d level=%d\n", a, pwm_duty(a), ocr, com, level);
        else
            printf("error pin %d has no PWM\n", a);
    } else if (!strcmp(cmd, "level") && n == 2 && a >= 0 && a < 20) {
        printf("level %d %d\n", a, levels[a]);
    } else if (!strcmp(cmd, "reset")) {
        avr_reset(avr);
        in_len = in_done = 0;
        printf("ok\n");
    } else if (!strcmp(cmd, "quit")) {
        printf("bye\n");
        fflush(stdout);
        exit(0);
    } else {
        printf("error unknown command: %s", line);
    }
    fflush(stdout);
}

static char cmdline[256];
static size_t cmd_len = 0;

static void poll_io(void)
{
    struct pollfd fds[2] = {{master, POLLIN, 0}, {0, POLLIN, 0}};
    if (poll(fds, 2, 0) <= 0) return;
    if ((fds[0].revents & POLLIN) && in_done == in_len) {
        ssize_t k = read(master, inbuf, sizeof inbuf);
        if (k > 0) { in_len = k; in_done = 0; }
    }
    if (fds[1].revents & (POLLIN | POLLHUP)) {
        char ch;
        ssize_t k;
        while ((k = read(0, &ch, 1)) == 1) {
            if (ch == '\n') {
                cmdline[cmd_len] = 0;
                command(cmdline);
                cmd_len = 0;
                break;
            }
            if (cmd_len < sizeof cmdline - 1) cmdline[cmd_len++] = ch;
        }
        if (k == 0) exit(0);  /* the test process went away */
    }
}

int main(int argc, char **argv)
{
    if (argc != 2) {
        fprintf(stderr, "usage: uno FIRMWARE.elf\n");
        return 2;
    }
    elf_firmware_t fw;
    memset(&fw, 0, sizeof fw);
    if (elf_read_firmware(argv[1], &fw) != 0) {
        fprintf(stderr, "uno: cannot read %s\n", argv[1]);
        return 2;
    }
    avr = avr_make_mcu_by_name("atmega328p");
    if (!avr) return 2;
    avr_init(avr);
    avr_load_firmware(avr, &fw);
    avr->frequency = F_CPU;
    avr->vcc = avr->avcc = avr->aref = 5000;
    avr->log = 0;

    uint32_t flags = 0;
    avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS('0'), &flags);
    flags &= ~(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
    avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT),
                            on_uart_out, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XON),
                            on_xon, NULL);
    avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUT_XOFF),
                            on_xoff, NULL);
    for (int pin = 0; pin < 20; pin++) {
        int bit;
        char port = port_of(pin, &bit);
        avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ(port), bit), on_pin,
                                (void *)(intptr_t)pin);
    }

    int slave;
    char name[128];
    struct termios raw;
    cfmakeraw(&raw);
    if (openpty(&master, &slave, name, &raw, NULL) < 0) {
        perror("uno: openpty");
        return 2;
    }
    fcntl(master, F_SETFL, fcntl(master, F_GETFL) | O_NONBLOCK);
    fcntl(0, F_SETFL, fcntl(0, F_GETFL) | O_NONBLOCK);
    /* the slave stays open here, so the pty lives on between clients */
    printf("pty %s\n", name);
    fflush(stdout);

    for (int pin = 0; pin < 20; pin++) driven[pin] = -1;
    wall0 = wall();
    uint64_t next_poll = 0;
    for (;;) {
        int state = avr_run(avr);
        if (state == cpu_Done || state == cpu_Crashed) {
            printf("crashed state=%d t=%.6f\n", state, sim_s());
            fflush(stdout);
            return 1;
        }
        if (avr->cycle < next_poll) continue;
        next_poll = avr->cycle + F_CPU / 10000; /* every 100 µs of chip time */
        poll_io();
        hold_driven();
        while (xon && in_done < in_len)
            avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT),
                          inbuf[in_done++]);
        if (follow_adc >= 0) {
            int mv = (int)(pwm_duty(follow_pin) * follow_mv + 0.5);
            if (mv != follow_last) {
                set_adc(follow_adc, mv);
                follow_last = mv;
            }
        }
        double ahead = sim_s() - (wall() - wall0);
        if (ahead > 0.002) {
            struct timespec ts = {0, (long)(ahead * 1e9)};
            nanosleep(&ts, NULL);
        }
    }
}

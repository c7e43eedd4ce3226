/*
 * A third-party reader of a run file that is being written: plain C on the system's HDF5
 * (Debian's libhdf5-dev, 1.10), opened as a SWMR reader.
 *
 *   swmr_follow RUN.h5 SECONDS
 *
 * waits for the file, then prints "rows N t_last T ok" each time /samples grows (T the last
 * row's t_s; ok/bad: every t_s read so far rises), until /status is no longer "running" or
 * SECONDS pass; then "status S". Exit 0, or 1 when the file never opened.
 */
#include <hdf5.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>
#include <unistd.h>

static double now(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return ts.tv_sec + ts.tv_nsec * 1e-9;
}

static void read_status(hid_t f, char *out)
{
    hid_t d = H5Dopen2(f, "/status", H5P_DEFAULT);
    hid_t t = H5Tcopy(H5T_C_S1);
    H5Tset_size(t, 16);
    memset(out, 0, 17);
    H5Drefresh(d);
    H5Dread(d, t, H5S_ALL, H5S_ALL, H5P_DEFAULT, out);
    H5Tclose(t);
    H5Dclose(d);
}

int main(int argc, char **argv)
{
    if (argc != 3) {
        fprintf(stderr, "usage: swmr_follow RUN.h5 SECONDS\n");
        return 2;
    }
    double limit = atof(argv[2]), t0 = now();
    hid_t f = -1;
    while (f < 0 && now() - t0 < limit) {
        H5E_BEGIN_TRY { f = H5Fopen(argv[1], H5F_ACC_RDONLY | H5F_ACC_SWMR_READ, H5P_DEFAULT); }
        H5E_END_TRY;
        if (f < 0) usleep(20000);
    }
    if (f < 0) {
        printf("never opened\n");
        return 1;
    }
    hid_t d = H5Dopen2(f, "/samples", H5P_DEFAULT);
    hid_t mt = H5Tcreate(H5T_COMPOUND, sizeof(double));
    H5Tinsert(mt, "t_s", 0, H5T_NATIVE_DOUBLE);
    hsize_t seen = 0;
    double last = -1e300;
    int rising = 1;
    char status[17];
    for (;;) {
        H5Drefresh(d);
        hid_t space = H5Dget_space(d);
        hsize_t n;
        H5Sget_simple_extent_dims(space, &n, NULL);
        if (n > seen) {
            hsize_t start = seen, count = n - seen;
            double *t = malloc(count * sizeof(double));
            H5Sselect_hyperslab(space, H5S_SELECT_SET, &start, NULL, &count, NULL);
            hid_t mem = H5Screate_simple(1, &count, NULL);
            if (H5Dread(d, mt, mem, space, H5P_DEFAULT, t) >= 0) {
                for (hsize_t i = 0; i < count; i++) {
                    if (!(t[i] > last)) rising = 0;
                    last = t[i];
                }
                seen = n;
                printf("rows %llu t_last %.6f %s\n", (unsigned long long)n, last,
                       rising ? "ok" : "bad");
                fflush(stdout);
            }
            H5Sclose(mem);
            free(t);
        }
        H5Sclose(space);
        read_status(f, status);
        if (strcmp(status, "running") != 0 || now() - t0 > limit) break;
        usleep(20000);
    }
    printf("status %s\n", status);
    H5Tclose(mt);
    H5Dclose(d);
    H5Fclose(f);
    return 0;
}

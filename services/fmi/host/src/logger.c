/* The FMI 2.0 logger callback for FMUs ddev loads: printf-format the message, hand it to
 * Rust (ddev_fmi2_log_sink in library.rs). */
#include <stdarg.h>
#include <stdio.h>

void ddev_fmi2_log_sink(void *env, const char *instance, int status, const char *category,
                        const char *message);

void ddev_fmi2_logger(void *env, const char *instance, int status, const char *category,
                      const char *format, ...) {
    char text[2048];
    va_list args;
    va_start(args, format);
    vsnprintf(text, sizeof text, format ? format : "", args);
    va_end(args);
    ddev_fmi2_log_sink(env, instance, status, category, text);
}

/* A file URI to a local path, the one parser of the FMUs' resource locations (the native FMUs' core
 * and the guard in front of pythonfmu's binary).
 *
 * Taken: file:///a/b, file:/a/b, file://localhost/a/b, with %XX escapes decoded; on Windows the drive
 * of file:///C:/a is kept (C:/a). Refused (0): another host's file (file://host/a), a relative path,
 * anything but a file URI, a malformed or NUL escape, a path longer than `outlen` - 1. Trailing
 * slashes are dropped. Returns 1 with the path in `out`. */
#ifndef CATHIL_FILE_URI_H
#define CATHIL_FILE_URI_H

#include <stddef.h>
#include <string.h>

static int file_uri_hex(char ch) {
    if (ch >= '0' && ch <= '9') return ch - '0';
    if (ch >= 'a' && ch <= 'f') return ch - 'a' + 10;
    if (ch >= 'A' && ch <= 'F') return ch - 'A' + 10;
    return -1;
}

/* Where the path of a local file URI starts (its first '/', still escaped), or NULL. */
static const char *file_uri_path_part(const char *uri) {
    const char *p = uri;
    if (strncmp(p, "file://", 7) == 0) {
        p += 7;
        if (strncmp(p, "localhost/", 10) == 0) p += 9;
    } else if (strncmp(p, "file:", 5) == 0) {
        p += 5;
    } else {
        return NULL;
    }
    return *p == '/' ? p : NULL; /* else another host's file, or a relative path */
}

static int file_uri_to_path(const char *uri, char *out, size_t outlen) {
    const char *p = file_uri_path_part(uri);
    size_t n = 0;
    if (!p) return 0;
#ifdef _WIN32
    if (p[0] == '/' && p[1] && p[2] == ':') p++; /* /C:/... */
#endif
    while (*p) {
        char ch = *p;
        if (ch == '%') {
            if (file_uri_hex(p[1]) < 0 || file_uri_hex(p[2]) < 0) return 0;
            ch = (char)(file_uri_hex(p[1]) * 16 + file_uri_hex(p[2]));
            if (!ch) return 0;
            p += 3;
        } else {
            p++;
        }
        if (n + 1 >= outlen) return 0;
        out[n++] = ch;
    }
    while (n > 1 && (out[n - 1] == '/' || out[n - 1] == '\\')) n--;
    out[n] = '\0';
    return 1;
}

#endif

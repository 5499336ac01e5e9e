/*
 * trusted_path: whether another local user could replace a program before the FMU's
 * layer runs it (compiled with cosim_fmi2.c, which declares replaceable()).
 *
 * The layer runs the Python that resources/python.txt or PATH names, as the host's user:
 * root, under some hosts. A path under a folder anyone can write to is another user's
 * choice of program. The path is resolved as the kernel does, one name at a time, and
 * refused if the file, a symbolic link on the way, or any folder it passes through
 *   - is writable by every user, unless it is a folder with the sticky bit (/tmp), where
 *     only an entry's owner can replace it; or
 *   - is owned by neither the user this process runs as nor root.
 * So /usr/bin/python3 passes for every user, and so do a user's own venvs under /tmp.
 * Group write is allowed: the group is chosen by an administrator.
 */
#define _GNU_SOURCE
#include <errno.h>
#include <limits.h>
#include <stdio.h>
#include <string.h>
#include <sys/stat.h>
#include <unistd.h>

#define MAX_LINKS 40 /* as the kernel's ELOOP limit */

/* 1 if `st` lets another user replace what `path` names, with the reason in `why` */
static int unsafe(const char *path, const struct stat *st, char *why, size_t size)
{
    uid_t me = geteuid();
    if (st->st_uid != me && st->st_uid != 0) {
        snprintf(why, size, "%s is owned by user %u, neither this process's user (%u) nor "
                 "root", path, (unsigned)st->st_uid, (unsigned)me);
        return 1;
    }
    if (S_ISLNK(st->st_mode))
        return 0; /* a link's own mode means nothing; its folder is checked */
    if ((st->st_mode & S_IWOTH) && !(S_ISDIR(st->st_mode) && (st->st_mode & S_ISVTX))) {
        snprintf(why, size, "%s is writable by every user (mode %04o%s)", path,
                 (unsigned)(st->st_mode & 07777), S_ISDIR(st->st_mode) ? ", no sticky bit" : "");
        return 1;
    }
    return 0;
}

/* 1 if another user could replace the program `path` names, with the reason in `why`;
 * 0 otherwise, and for a path that does not resolve (running it fails on its own). */
int replaceable(const char *path, char *why, size_t size)
{
    char todo[2 * PATH_MAX], done[PATH_MAX] = "", next[PATH_MAX], target[PATH_MAX];
    struct stat st;
    if (path[0] == '/')
        snprintf(todo, sizeof todo, "%s", path);
    else if (getcwd(next, sizeof next))
        snprintf(todo, sizeof todo, "%s/%s", next, path);
    else
        return 0;
    if (lstat("/", &st) == 0 && unsafe("/", &st, why, size))
        return 1;
    int links = 0;
    char *rest = todo;
    while (*rest) {
        while (*rest == '/')
            rest++;
        size_t n = strcspn(rest, "/");
        if (n == 0)
            break;
        if (n == 1 && rest[0] == '.') {
            rest += n;
            continue;
        }
        if (n == 2 && rest[0] == '.' && rest[1] == '.') {
            char *slash = strrchr(done, '/'); /* `done` has no links: a checked folder */
            if (slash)
                *slash = 0;
            rest += n;
            continue;
        }
        if ((size_t)snprintf(next, sizeof next, "%s/%.*s", done, (int)n, rest) >= sizeof next)
            return 0;
        rest += n;
        if (lstat(next, &st) != 0)
            return 0;
        if (unsafe(next, &st, why, size))
            return 1;
        if (!S_ISLNK(st.st_mode)) {
            snprintf(done, sizeof done, "%s", next);
            continue;
        }
        ssize_t len = readlink(next, target, sizeof target - 1);
        if (len < 0 || ++links > MAX_LINKS)
            return 0;
        target[len] = 0;
        char joined[2 * PATH_MAX];
        if ((size_t)snprintf(joined, sizeof joined, "%s/%s", target, rest) >= sizeof joined)
            return 0;
        snprintf(todo, sizeof todo, "%s", joined);
        rest = todo;
        if (target[0] == '/')
            done[0] = 0; /* an absolute link starts again at the root, checked above */
    }
    return 0;
}

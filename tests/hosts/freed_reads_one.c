/* LD_PRELOAD for the exit tests: C++'s operator delete never hands a block back and
 * leaves every 32-bit word of it reading 1. Code that releases a std::shared_ptr whose
 * control block was already freed then finds a use count of 1 and calls through a
 * vtable pointer of 0x100000001: a segfault at once, where the normal allocator turns
 * the same write into a rare "corrupted double-linked list" much later. */
#define _GNU_SOURCE
#include <malloc.h>
#include <stddef.h>
#include <stdint.h>

static void fill_with_ones(void *p, size_t size)
{
    uint32_t *word = p;
    for (size_t i = 0; p && i < size / sizeof *word; i++)
        word[i] = 1;
}

void _ZdlPvm(void *p, size_t size) { fill_with_ones(p, size); }          /* delete(p, n) */
void _ZdlPv(void *p) { fill_with_ones(p, p ? malloc_usable_size(p) : 0); } /* delete(p) */

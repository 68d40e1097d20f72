# Builds the C example against the shared library and runs it on the bundled replay
# example. `make` from this directory; TARGET is cargo's target directory.
ROOT := ../..
TARGET ?= $(or $(CARGO_TARGET_DIR),$(ROOT)/target)
LIBDIR := $(TARGET)/release
CC ?= cc
CFLAGS ?= -std=c11 -O2 -Wall -Wextra -Werror -pedantic

run: vislink_example
	./vislink_example $(ROOT)/scenarios/replay-example/setup.toml \
	    $(ROOT)/scenarios/replay-example/log.csv est.csv free-camera.toml

vislink_example: main.c $(ROOT)/include/vislink.h
	cargo build --release -p vislink-c
	$(CC) $(CFLAGS) -I$(ROOT)/include main.c -o $@ \
	    -L$(LIBDIR) -lvislink_c -Wl,-rpath,$(abspath $(LIBDIR)) -lm

clean:
	rm -f vislink_example est.csv

.PHONY: run clean

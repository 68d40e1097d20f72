# Builds the C++ example against the static library and runs it. `make` from this
# directory; TARGET is cargo's target directory. With ViSP installed (pkg-config visp) the
# program says so; it runs its own simulator either way.
ROOT := ../..
TARGET ?= $(or $(CARGO_TARGET_DIR),$(ROOT)/target)
LIBDIR := $(TARGET)/release
CXX ?= c++
CXXFLAGS ?= -std=c++17 -O2 -Wall -Wextra -Werror -pedantic
VISP := $(shell pkg-config --exists visp 2>/dev/null && echo -DVISLINK_HAVE_VISP)

run: vislink_ibvs
	./vislink_ibvs camera.toml

vislink_ibvs: main.cpp $(ROOT)/include/vislink.h
	cargo build --release -p vislink-c
	$(CXX) $(CXXFLAGS) $(VISP) -I$(ROOT)/include main.cpp -o $@ \
	    $(LIBDIR)/libvislink_c.a -lpthread -ldl -lm

clean:
	rm -f vislink_ibvs

.PHONY: run clean

# Builds the C++ examples against the static library and runs them. `make` from this
# directory; TARGET is cargo's target directory. The self-contained IBVS example always; the
# ViSP client (visp_pioneer.cpp) only where ViSP is installed (pkg-config visp, Debian's
# libvisp-dev), else `make` says it is skipped.
ROOT := ../..
TARGET ?= $(or $(CARGO_TARGET_DIR),$(ROOT)/target)
LIBDIR := $(TARGET)/release
CXX ?= c++
CXXFLAGS ?= -std=c++17 -O2 -Wall -Wextra -Werror -pedantic
LIBS := $(LIBDIR)/libvislink_c.a -lpthread -ldl -lm
HAVE_VISP := $(shell pkg-config --exists visp 2>/dev/null && echo yes)
VISP := $(if $(HAVE_VISP),-DVISLINK_HAVE_VISP)
# ViSP's include directories as system ones, so that -Werror applies to this code only.
VISP_CFLAGS := $(if $(HAVE_VISP),$(patsubst -I%,-isystem %,$(shell pkg-config --cflags visp)))
VISP_LIBS := $(if $(HAVE_VISP),$(shell pkg-config --libs visp))

run: vislink_ibvs $(if $(HAVE_VISP),vislink_visp_pioneer)
	./vislink_ibvs camera.toml
ifeq ($(HAVE_VISP),yes)
	./vislink_visp_pioneer pioneer-pan.toml
else
	@echo "ViSP (libvisp-dev) not found: the ViSP client visp_pioneer.cpp is skipped"
endif

$(LIBDIR)/libvislink_c.a: FORCE
	cargo build --release -p vislink-c

vislink_ibvs: main.cpp $(ROOT)/include/vislink.h $(LIBDIR)/libvislink_c.a
	$(CXX) $(CXXFLAGS) $(VISP) -I$(ROOT)/include main.cpp -o $@ $(LIBS)

vislink_visp_pioneer: visp_pioneer.cpp $(ROOT)/include/vislink.h $(LIBDIR)/libvislink_c.a
	$(CXX) $(CXXFLAGS) $(VISP_CFLAGS) -I$(ROOT)/include visp_pioneer.cpp -o $@ \
	    $(VISP_LIBS) $(LIBS)

clean:
	rm -f vislink_ibvs vislink_visp_pioneer

.PHONY: run clean FORCE

# The live example's two programs against an installed libdfinenet (scripts/install-c.sh):
#   make -C examples/live PREFIX=/opt/dfinenet
# The camera decodes PNG/JPEG with stb_image (Debian: libstb-dev).
PREFIX ?= /usr/local
PKG = PKG_CONFIG_PATH=$(PREFIX)/lib/pkgconfig pkg-config
FLAGS = -O2 -Wall -Wextra -Wpedantic $(shell $(PKG) --cflags dfinenet)
LIBS = $(shell $(PKG) --libs dfinenet) -Wl,-rpath,$(PREFIX)/lib

all: dfinenet_camera dfinenet_planner

dfinenet_camera: camera.cpp
	$(CXX) -std=c++17 $(FLAGS) $< -o $@ $(LIBS) -lstb

dfinenet_planner: planner.c
	$(CC) -std=c11 $(FLAGS) $< -o $@ $(LIBS) -lm

clean:
	rm -f dfinenet_camera dfinenet_planner

.PHONY: all clean

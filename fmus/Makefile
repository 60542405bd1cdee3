# Builds the actuator FMUs from their C sources with gcc: build/IEHA.fmu and build/ElectricDrive.fmu.
#
#   make -C fmus PYTHON=/path/to/venv/python     (run by ./dev on every set-up; a no-op when up to date)
#
# Per model: generate.py turns <dir>/variables.toml into modelDescription.xml and sources/model_vars.h,
# the sources (shared src/, the model's model.c and config.h, the FMI 2.0 headers bundled with fmpy)
# are copied into build/<Model>/sources/, the binary is compiled from that copy, and the folder is zipped.
# So every FMU holds exactly the sources it was built from, and sources/build.sh rebuilds it elsewhere.

PYTHON ?= python3
ifeq ($(origin CC),default)
CC := gcc
endif
FMI_INC := $(shell $(PYTHON) -c "import fmpy, os; print(os.path.join(os.path.dirname(fmpy.__file__), 'c-code'))")
ifeq ($(strip $(FMI_INC)),)
$(error cannot find fmpy's c-code folder with $(PYTHON): pass PYTHON=<python with fmpy>)
endif
CFLAGS ?= -O2
CFLAGS += -std=c99 -Wall -Wextra -fPIC -fvisibility=hidden
LDLIBS := -lm
FMI_HEADERS := fmi2Functions.h fmi2FunctionTypes.h fmi2TypesPlatform.h
BUILD := build

all: $(BUILD)/IEHA.fmu $(BUILD)/ElectricDrive.fmu $(BUILD)/SEA.fmu

# $(1) model identifier, $(2) model folder
define fmu_rules
$(1)_STAGE := $(BUILD)/$(1)
$(1)_SRC := $$($(1)_STAGE)/sources
$(1)_COPIED := $$($(1)_SRC)/fmu_common.c $$($(1)_SRC)/fmu_common.h $$($(1)_SRC)/model.c $$($(1)_SRC)/config.h \
               $$(addprefix $$($(1)_SRC)/,$(FMI_HEADERS))
$(1)_GENERATED := $$($(1)_STAGE)/modelDescription.xml $$($(1)_SRC)/model_vars.h $$($(1)_SRC)/build.sh
$(1)_SO := $$($(1)_STAGE)/binaries/linux64/$(1).so

$$($(1)_GENERATED) &: $(2)/variables.toml generate.py
	@mkdir -p $$($(1)_SRC)
	$(PYTHON) generate.py files $(2) $$($(1)_STAGE)

$$($(1)_SRC)/%: src/% | $$($(1)_SRC)/model_vars.h
	cp $$< $$@
$$($(1)_SRC)/model.c: $(2)/model.c | $$($(1)_SRC)/model_vars.h
	cp $$< $$@
$$($(1)_SRC)/config.h: $(2)/config.h | $$($(1)_SRC)/model_vars.h
	cp $$< $$@
$$($(1)_SRC)/fmi2%.h: $(FMI_INC)/fmi2%.h | $$($(1)_SRC)/model_vars.h
	cp $$< $$@

$$($(1)_SO): $$($(1)_COPIED) $$($(1)_GENERATED)
	@mkdir -p $$(dir $$@)
	$(CC) $(CFLAGS) -I$$($(1)_SRC) -shared -o $$@ $$($(1)_SRC)/fmu_common.c $$($(1)_SRC)/model.c $(LDLIBS)

$(BUILD)/$(1).fmu: $$($(1)_SO) $$($(1)_COPIED) $$($(1)_GENERATED)
	$(PYTHON) generate.py pack $$($(1)_STAGE) $$@
	@echo "[fmus] built $$@"
endef

$(eval $(call fmu_rules,IEHA,ieha))
$(eval $(call fmu_rules,ElectricDrive,electric))
$(eval $(call fmu_rules,SEA,sea))

clean:
	rm -rf $(BUILD)

.PHONY: all clean

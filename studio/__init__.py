"""DiscoForcing Studio: the viser web app (music in, an SMPL avatar and a simulated G1 dancing out).

Run it with ``discoforcing studio`` or ``python -m studio.app``. The modules, each one idea:

- ``app``       wiring: scene, GUI and the loop that only sends what changed;
- ``source``    the tiny protocol the app needs from a motion source (``core.engine.Engine`` or
                ``studio.playback.MotionPlayback``) and ``open_source`` that picks one;
- ``playback``  ``MotionPlayback``: a recorded take played on the music clock;
- ``audio``     the bridge to ``core.audio`` (with a small fallback while it is missing);
- ``audio_out`` sounddevice output delayed by the engine latency, or a clock-driven null output;
- ``scene``     avatar (skinned mesh), G1 (one node per body), floor, beat ring;
- ``gui``       the panel, built by one function returning a dataclass of handles;
- ``uploads``   validating and storing the user's own music files;
- ``recorder``  recording a take and exporting .npz / .bvh / the robot's 50 Hz trajectory;
- ``demo``      the scripted music-transition demo;
- ``readouts``  the page's numbers, status line, error list and plot series, as text and arrays;
- ``browser``   the page in headless Chromium (Playwright): opening it, screenshots;
- ``ticklog``   per-tick wall, CPU and run-queue wait of the engine thread, and their summary;
- ``bench``     ``python -m studio.bench``: the tick budget with 0, 1 and 4 pages open;
- ``soak``      an hour of one page and a scripted user (``python -m studio.bench --soak``);
- ``wander``    an hour of the studio driven through its own calls: how far the dancer strays,
                where each exported take starts (``python -m studio.wander``);
- ``figures``   the README's figures, each rendered from ``docs/figures.json`` (one record);
- ``controls_text`` each control's words, one place for the page's hint and the README's row;
- ``avsync``    what you hear against what you see, through a real sound server and page.
"""

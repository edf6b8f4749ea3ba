# Writes plant/models/forearm.toml from plant/models/forearm_geometry.json (paths, PCSA and
# their sources; the paths fitted by plant/examples/fit_forearm_geometry.rs).
# Usage: python3 plant/examples/write_forearm_model.py plant/models/forearm_geometry.json plant/models/forearm.toml
# Edit the inputs (forearm_geometry.json: PCSAs, their notes and sources; this file: the SOURCES
# header), never forearm.toml by hand: tests/test_forearm_model.py regenerates it and requires
# the shipped file byte for byte.
import json, sys, math
geom = json.load(open(sys.argv[1]))
L = 0.2689
out = []
w = out.append
w('''# Right forearm: musculoskeletal-exoskeletal model for Ueda et al. (seed 000), eq. (1).
# Units: kg, m, kg m^2, N, Pa, rad. Frames (all parallel at q = 0): x anterior, y proximal
# (up the humerus), z lateral; origin of the humerus (ground) frame at the elbow joint centre.
# At q = 0 the arm hangs, the elbow is extended, the forearm is in neutral rotation (thumb
# anterior, palm facing medially), the wrist is straight.
#
# SOURCES (keys used below)
# [deLeva1996]  de Leva P., Adjustments to Zatsiorsky-Seluyanov's segment inertia parameters,
#               J Biomech 29(9):1223-1230, 1996, Table 4 (male): forearm length 268.9 mm,
#               mass 1.62 % of body mass, CoM 45.74 % from the elbow, radii of gyration
#               27.6/26.5/12.1 % (sagittal/transverse/longitudinal); hand length 86.2 mm (wrist to
#               3rd metacarpale), 0.61 %, CoM 79.00 %, radii 62.8/51.3/40.1 %. Body mass 73.0 kg
#               (the reference male sample of that table).
# [AAOS1965]    American Academy of Orthopaedic Surgeons, Joint Motion: Method of Measuring and
#               Recording, 1965: elbow flexion 0-150 deg, pronation 80, supination 80, wrist
#               flexion 80, extension 70, radial deviation 20, ulnar deviation 30 deg.
# [LC1996]      Lemay M.A., Crago P.E., A dynamic model for simulating movements of the elbow,
#               forearm, and wrist, J Biomech 29(10):1319-1330, 1996: moment-arm regressions
#               (5th-order polynomials in the joint angle, cm), as tabulated by the MotCo project
#               page "MuscleArms" (biomed.bas.bg), which Ueda et al. cite as ref. [8].
# [FIT]         Attachment and via points: placed at the anatomical landmark named in each
#               muscle's description, then moved by plant/examples/fit_forearm_geometry.rs so that
#               the wire's moment arms reproduce the [LC1996] curves (elbow flexion 0-130 deg;
#               wrist flexion -60..60 deg where [LC1996] gives a curve). They are NOT measured
#               coordinates; muscles without an [LC1996] curve (SUP, PQ, FCU) keep the landmark
#               placement. Straight segments, no wrapping: via points stand for the surfaces
#               the muscles slide over.
# [Murray2000]  Murray W.M., Buchanan T.S., Delp S.L., The isometric functional capacity of
#               muscles that cross the elbow, J Biomech 33(8):943-952, 2000 (abstract): triceps
#               (three heads together) PCSA 14.9 cm^2, brachioradialis 1.2 cm^2; optimal fascicle
#               length of brachioradialis 17.7 cm and of pronator teres 5.5 cm.
# [arm26]       OpenSim arm26 model (OpenSim Development Team, adapted from Holzbaur, Murray and
#               Delp 2005, Ann Biomed Eng 33:829-840; licence CC BY 3.0): max isometric force,
#               optimal fibre length and tendon slack length of TRIlong, TRIlat, TRImed, BIClong,
#               BICshort, BRA.
# [arm26xMurray] PCSA = F0[arm26] x 14.9 cm^2 / (F0 TRIlong + TRIlat + TRImed)[arm26]
#               = F0 x 7.2785e-7 m^2/N: arm26's relative muscle sizes scaled to Murray's
#               triceps PCSA (the specific tension this implies is 137 N/cm^2).
# [Gonzalez1997osim] OpenSim wrist model of Gonzalez R.V., Buchanan T.S., Delp S.L., How muscle
#               architecture and moment arms affect wrist flexion-extension moments, J Biomech
#               30(7):705-712, 1997, as distributed in github.com/opensim-org/opensim-models,
#               Models/WristModel/wrist.osim (commit 2c161f9908349a745e49bb7420ec7ef1079348dc):
#               max_isometric_force / optimal_fiber_length / tendon_slack_length of FCR 59.7 N /
#               0.0628 / 0.2185 m, FCU 102.6 / 0.0509 / 0.242, ECU_pre-surgery 117 / 0.0622 / 0.231,
#               ECRB 122.9 / 0.0585 / 0.2205, ECRL 65.7 / 0.0936 / 0.2026, PL 20.7 / 0.0638 / 0.236,
#               FDSI 51.3, FDSM 75.9, FDSR 48.3, FDSL 12.0 N; FDPI 53.1, FDPM 66.9, FDPR 51.6,
#               FDPL 66 N. The tendon slack lengths belong to that model's paths (origin to
#               metacarpal) and are not used by this model's kinematics.
# [Gonzalez30]  The specific tension of [Gonzalez1997osim]: 30 N/cm^2 (0.3 MPa). Its eight
#               digital-flexor forces divided by the per-finger PCSAs of [Lieber1992] Table I (FDS
#               1.71 / 2.53 / 1.61 / 0.40, FDP 1.77 / 2.23 / 1.72 / 2.20 cm^2, index / middle / ring
#               / little) give 30.0 N/cm^2 for all eight, to the model's last digit: that model's
#               forces are F0 = PCSA x 30 N/cm^2. Hence PCSA = F0 / (30 N/cm^2) = F0 x 3.33333e-6
#               m^2/N for the wrist muscles too (FCR, FCU, PL, ECRL, ECRB, ECU). That these six use
#               the same stress as the digital flexors is the model's uniform convention, checked
#               only on the digital flexors (their PCSAs in the paper's table were not read). This
#               replaces the earlier assumption that the wrist model used arm26's specific tension
#               (137 N/cm^2), which made these PCSAs 137/30 = 4.58x too small.
# [Lieber1992]  Lieber R.L., Jacobson M.D., Fazeli B.M., Abrams R.A., Botte M.J., Architecture of
#               selected muscles of the arm and forearm, J Hand Surg 17A:787-798, 1992. Table I,
#               PCSA per finger of FDS (index, both bellies) 1.71, middle 2.53, ring 1.61, little 0.40
#               cm^2 and of FDP 1.77 / 2.23 / 1.72 / 2.20 cm^2, as transcribed (with this citation)
#               in github.com/erikeppinger/force-curve-lab, data/exercises/edge-lift.json (commit
#               0a3dc179ee10910cacbf8c53adcc99f97b4e2519, "pcsa" / "pcsaSource"); the paper itself
#               was not read. The transcription agrees with [Gonzalez1997osim] (whose sizes come
#               from this paper, per that project's docs/reading-list.md) at one stress for all
#               eight values (see [Gonzalez30]).
# [Holzbaur2005] Holzbaur K.R.S., Murray W.M., Delp S.L., A model of the upper extremity for
#               simulating musculoskeletal surgery and analyzing neuromuscular control, Ann Biomed
#               Eng 33(6):829-840, 2005: table of muscle parameters (peak isometric force, PCSA,
#               optimal fibre length, tendon slack length, pennation).
# [Holzbaur2005hagen] [Holzbaur2005] values as transcribed (each tagged 'Holzbaur; 2005') in
#               github.com/danhagen/NonlinearControl, muscle_settings.py (commit
#               61c2b1fd5b861ea9c267038d7981bd31fd54128d), "Maximum Isometric Force" / "PCSA" of
#               PRO_Settings (pronator teres: 566.2 N, 4.0 cm^2; its optimal fibre length 4.9 cm,
#               tendon slack length 9.8 cm and pennation 10 deg are those of PT) and AN_Settings
#               (anconeus: 350.0 N, 2.5 cm^2; optimal fibre length 2.7 cm). The paper itself was
#               not read. Its elbow muscles agree with [arm26] (BRA 987.3 N, TRIlong 798.5 N,
#               TRIlat = TRImed = BIClong 624.3 N, BICshort 435.6 N), so the forces convert to
#               PCSA by [arm26xMurray] like the other elbow muscles: PT 4.121 cm^2 (Holzbaur's own
#               PCSA 4.0), ANC 2.547 cm^2 (2.5). The file has no supinator or pronator quadratus.
# [UNSOURCED]   PQ (PCSA) and SUP (peak force): the numbers are the model author's recollection
#               of [Lieber1992] (PQ 2.07 cm^2) and [Holzbaur2005] (SUP 476 N); no copy of either
#               table, nor any other published value for these two muscles, was found in the
#               stored public sources searched (pages, code; the Gonzalez wrist model has none of
#               them; the MoBL model may not be used: its licence is non-commercial). They are
#               kept only so the model has these muscles; verify against the papers before
#               relying on them. Searched (pages, docs, code, issues: Lieber 1990 and 1992, An et
#               al. 1981, Langenderfer 2004, Holzbaur 2005, Amis 1979, Klein Breteler 1999 / DAS3,
#               Garner and Pandy 2003, Lieber and Friden 2000, Mirakhorlo 2016, Saul 2015): only
#               the opening pages of those papers could be read (no table), and no stored model or
#               data file gives these two muscles' sizes with a traceable source (AnyBody's AMMR
#               gives volumes without per-muscle sources; CusToM's ArmMusclesPennestri.m lists SUP
#               30 N, PQ 78 N mixed with arm26 values; MyoSuite's myoarm gives SUP 339.1 N and PQ
#               284.7 N without a per-muscle source; DAS3 copies, e.g. mmcinnes123/OMC_Repo
#               das3.osim, split them into elements and are too long to read to those muscles
#               here). PT and ANC were [UNSOURCED] until [Holzbaur2005hagen] (PT was 4.13 cm^2,
#               ANC 350 N, now 4.121 cm^2 and the same 350 N). Searched again, none citable:
#               Holzbaur 2007 J Biomech 40:742 muscle volumes (for PCSA = volume / fibre length:
#               only its abstract is stored, and the public code citing it says its per-muscle
#               table was not readable either); Lieber and Jacobson 1992, Lieber and Friden 2000,
#               Garner and Pandy 2003, Neumann's kinesiology PCSA table (pages: opening pages or
#               a blog quote only); OpenSim/SIMM copies of the Holzbaur model (code strings "SUP",
#               "PQ", "beginmuscle SUP", max_isometric_force 476 / 75.5, supinator_brevis,
#               pron_quad_1, "| Supinator |", "| Pronator quadratus |"): opensim-org/
#               opensim-models has only arm26 and the wrist model for the arm; every stored version
#               of danhagen's muscle_settings (NonlinearControl and its commented copies) stops at
#               PRO and AN; a DAS3 simplification script sums supinator_1-5 and pron_quad_1-3 fmax
#               from a model_struct.mat that is not stored as text; zailermd-lgtm/NMSK_Atlas
#               data/muscles/upper_limb/supinator_r.json and pronator_quadratus_r.json (commit
#               05ceacf8) give SUP 2.30 cm^2, PQ 0.90 cm^2 "from Holzbaur 2005" but are rounded
#               estimates, not a transcription (their PT 4.3 cm^2 / 50 mm and ANC 2.0 cm^2 / 30 mm
#               disagree with Holzbaur's 4.0 / 49 mm and 2.5 / 27 mm in [Holzbaur2005hagen]);
#               AnyBody AMMR ArmData1.1/ArmModelMuscleParameters.any names its sources (VU study,
#               Yamaguchi 1990, Holzbaur 2005, Lieber 1992 ...) only for the file as a whole; the
#               issues corpus has no thread quoting these two muscles' parameters.
# [Ueda]        Ueda, Ding, Matsugashita, Oya, Ogasawara, seed paper: 8 actuators, 20 mm diameter,
#               0.4 MPa, 60 N, C = 1.0e-4 pi m^2; epsilon = 0.7e6 N/m^2 (after Karlsson 1992).
# [EXO]         Exoskeleton attachment points: this project's design, not the paper's (it gives
#               none). A McKibben actuator shortens by at most its stroke (below), so an actuator's
#               length may change over the workspace by no more than rated_contraction x L0: with
#               the straight cuff-to-cuff paths of the first version the elbow flexor had to
#               shorten 80 %. Now the elbow actuators lie on the lateral exoskeleton bars (z = 5
#               cm, outside the arm, in the hinge's plane: no body in the way), from the upper-arm
#               cuff near the shoulder (27 cm above the elbow, 5 cm anterior/posterior) to short
#               levers on the forearm bar at the hinge: 30 mm below it (flexor) and, like an
#               olecranon, 28 mm above it (extensor), for moment arms of 10-30 mm that keep one
#               sign over 0-150 deg. The wrist actuators run from the proximal forearm cuff (5 cm
#               below the elbow) to the hand cuff at the base of the palm, 20 mm distal of the
#               wrist centre (a hand point far from the wrist makes wrist flexion change every
#               wrist actuator's length). The pronation pair is unchanged (13 %). Rest lengths L0:
#               the longest length over a 9-per-axis grid of the full coordinate ranges
#               (fmu/models/exoskeleton/examples/actuator_workspace.rs), + 0.01 mm, so contraction
#               >= 0 in every admissible posture; the largest contraction is then 19.0 % over the
#               workspace grid (inner 90 % of the ranges) and 19.4 % over the full ranges, below
#               the rated 20 %, and E(q) keeps rank 4 (sigma_min 6.0 mm, plant/tests/arm.rs).
# [McKibben]    rated_contraction = 0.20: the contraction at which the actuator pulls p_max = 60 N
#               at 0.4 MPa [Ueda]; with the ideal McKibben model (plant::pneumatic, Chou and
#               Hannaford 1996, Tondu and Lopez 2000) it fixes the braid angle alpha0 = 38.3 deg,
#               whose largest contraction is 26.5 %, the "typically 25 %" of standard McKibben
#               actuators (Soft Robotics Toolkit, Pneumatic Artificial Muscles,
#               softroboticstoolkit.com/book/pneumatic-artificial-muscles). Reading 60 N as the
#               force at rest length instead (rated 0) gives alpha0 = 49.3 deg, close to the
#               braid's neutral 54.7 deg, and a stroke of 11.4 %, which no straight or levered
#               routing of the paper's 4-DOF device fits (0.4 MPa on C = pi (10 mm)^2 is 126 N,
#               so 60 N is about half of it: a force near the end of the stroke, not at rest).
#               With rated 0.20, 60 N at 0.4 MPa is available everywhere in the 0-20 % stroke.
''')
w('name = "right_forearm"')
w('gravity = [0.0, -9.80665, 0.0]  # standard gravity, arm hanging along -y')
w('max_muscle_stress = 0.7e6      # [Ueda] epsilon, f_max = epsilon PCSA')
w('')
w('[source]')
w('gravity = "standard gravity (CGPM 1901)"')
w('max_muscle_stress = "[Ueda] Step 1, after Karlsson and Peterson 1992"')
w('')
m_f = 0.0162*73.0; m_h = 0.0061*73.0; Lh = 0.0862
def I(m, l, ks): return [m*(k*l)**2 for k in ks]
If = I(m_f, L, [0.276, 0.121, 0.265])  # x sagittal, y longitudinal, z transverse
Ih = I(m_h, Lh, [0.513, 0.401, 0.628])  # hand turned 90 deg (neutral): x transverse, z sagittal
w('[[segments]]\nname = "humerus"\nsource = "ground: the shoulder is locked; the humerus hangs vertically"\n')
def segment(name, parent, mass, source, joint, body=""):
    """One [[segments]] table: `mass` and `body` (centre of mass and inertia lines) as written,
    then its source and its joint's (coordinate, origin, axis, range) lines."""
    coordinate, origin, axis, limits = joint
    return (f'[[segments]]\nname = "{name}"\nparent = "{parent}"\nmass = {mass}\n{body}'
            f'source = "{source}"\n[segments.joint]\ncoordinate = "{coordinate}"\n'
            f'origin = {origin}\naxis = {axis}\nrange = {limits}\n')


w(segment("ulna", "humerus", f"{m_f:.6g}  # 0.0162 x 73 kg [deLeva1996]; the whole forearm (see source)",
          "[deLeva1996] forearm; its mass is carried by the ulna: the radius, which pronates, is given none (the forearm's own pronation inertia is neglected, the hand's is kept)",
          ("elbow_flexion", "[0.0, 0.0, 0.0]", "[0.0, 0.0, 1.0]  # flexion turns the forearm anterior",
           f"[0.0, {math.radians(150):.6g}]  # 0..150 deg [AAOS1965]"),
          f"center_of_mass = [0.0, {-0.4574*L:.6g}, 0.0]  # 45.74 % of 268.9 mm [deLeva1996]\n"
          f"inertia = [{If[0]:.6g}, {If[1]:.6g}, {If[2]:.6g}, 0.0, 0.0, 0.0]  # m (k L)^2, k = 0.276, 0.121, 0.265 [deLeva1996]\n"))
w(segment("radius", "ulna", "0.0",
          "pronation axis along the forearm's long axis through the elbow and wrist centres (the anatomical radial-head-to-ulnar-head axis is a few degrees oblique: simplification)",
          ("pronation", "[0.0, 0.0, 0.0]", "[0.0, 1.0, 0.0]  # positive = pronation, 0 = neutral",
           f"[{-math.radians(80):.6g}, {math.radians(80):.6g}]  # supination 80, pronation 80 deg [AAOS1965]")))
w(segment("carpus", "radius", "0.0", "massless intermediate frame of the two-axis wrist",
          ("wrist_flexion", f"[0.0, {-L:.6g}, 0.0]  # wrist joint centre, 268.9 mm from the elbow [deLeva1996]",
           "[1.0, 0.0, 0.0]  # positive = flexion (palm side, -z at neutral)",
           f"[{-math.radians(70):.6g}, {math.radians(80):.6g}]  # extension 70, flexion 80 deg [AAOS1965]")))
w(segment("hand", "carpus", f"{m_h:.6g}  # 0.0061 x 73 kg [deLeva1996]",
          "[deLeva1996] hand; the radii of gyration are assigned to axes turned by the neutral forearm rotation",
          ("wrist_deviation", "[0.0, 0.0, 0.0]", "[0.0, 0.0, 1.0]  # positive = radial deviation (towards the thumb, +x)",
           f"[{-math.radians(30):.6g}, {math.radians(20):.6g}]  # ulnar 30, radial 20 deg [AAOS1965]"),
          f"center_of_mass = [0.0, {-0.79*Lh:.6g}, 0.0]  # 79.00 % of 86.2 mm [deLeva1996]\n"
          f"inertia = [{Ih[0]:.6g}, {Ih[1]:.6g}, {Ih[2]:.6g}, 0.0, 0.0, 0.0]  # m (k L)^2, k = 0.513, 0.401, 0.628 [deLeva1996]\n"))
for m in geom["muscles"]:
    w('[[muscles]]')
    w(f'name = "{m["name"]}"')
    w(f'description = "{m["description"]}"')
    w(f'pcsa = {m["pcsa"]:.6g}  # {m["pcsa_note"]}')
    if "lopt" in m: w(f'optimal_fiber_length = {m["lopt"]}  # {m["lopt_src"]}')
    if "lts" in m: w(f'tendon_slack_length = {m["lts"]}  # {m["lts_src"]}')
    w('path = [')
    for seg, p in m["path"]:
        w(f'  {{ segment = "{seg}", position = [{p[0]:.5f}, {p[1]:.5f}, {p[2]:.5f}] }},')
    w(']')
    w('[muscles.source]')
    w(f'pcsa = "{m["pcsa_src"]}"')
    w(f'geometry = "{m["geom_src"]}"')
    w('')
for a in geom["actuators"]:
    w('[[actuators]]')
    w(f'name = "{a["name"]}"')
    w(f'description = "{a["description"]}"')
    w('cross_section_area = 3.14159265358979e-4  # C = 1.0e-4 pi m^2 [Ueda] (pi (10 mm)^2)')
    w('max_force = 60.0  # p_max [Ueda]')
    w('max_pressure = 0.4e6  # [Ueda]')
    w('rated_contraction = 0.2  # [McKibben] p_max at 0.4 MPa up to 20 % contraction; fixes the braid angle (38.3 deg)')
    w(f'rest_length = {a["rest_length"] + 1e-5:.5f}  # [EXO] longest length over the full coordinate ranges (+ 0.01 mm for rounding)')
    w('path = [')
    for seg, p in a["path"]:
        w(f'  {{ segment = "{seg}", position = [{p[0]:.5f}, {p[1]:.5f}, {p[2]:.5f}] }},')
    w(']')
    w('[actuators.source]')
    w('geometry = "[EXO]"')
    w('limits = "[Ueda]"')
    w('rated_contraction = "[McKibben]"')
    w('')
open(sys.argv[2], 'w').write("\n".join(out))

"""A skill's ProMP (thesis Sec. 3.4.1) together with the demonstrations it is learned from, persisted so that
a restart loses nothing and no demonstration is learned twice.

The ProMP is fitted to the shipped demonstrations plus every learned one. Each learned demonstration is one
file, <model>.demonstrations/<id>.json, written atomically under the content id of the message it came
from; that single write is what learning it means, and the ids it records are the learner's seen-set. The
model file <model>.json is derived from them: it names the demonstrations it was fitted to (and the shipped
file's content id), and is refitted from all of them when it is missing, unreadable (set aside) or names
another set (a crash between the two writes). A demonstration outside the arm's joint limits is refused
with a reason, when it arrives and when a stored one is read; a stored file that cannot be read is set
aside. A model file of the earlier format (all demonstrations inside it) is split into demonstration files.
"""
import os

import numpy as np

from manip_learning_ros import storage
from manip_learning_ros.adaptation.promp import ProMP

FORMAT = 'promp_store/1'


class ProMPStore:
    """The ProMP of one skill, its shipped and learned demonstrations, persisted at model_file."""

    def __init__(self, model_file, shipped, n_basis, n_steps, lower, upper, warn=None):
        """shipped: list of (stamps, positions); lower, upper: joint limits (rad)."""
        self.model_file = model_file
        self.directory = os.path.splitext(model_file)[0] + '.demonstrations'
        self.n_basis, self.n_steps = int(n_basis), int(n_steps)
        self.lower, self.upper = np.asarray(lower, float), np.asarray(upper, float)
        self.warn = warn or (lambda message: None)
        self.shipped = [(np.asarray(s, float), np.asarray(p, float)) for s, p in shipped]
        self.shipped_id = storage.content_id(*[a for demo in self.shipped for a in demo])
        migrated = self._migrate()
        self.learned = self._read_learned()        # {file stem: (ids, stamps, positions)}
        self.promp = None if migrated else self._read_model()
        if self.promp is None:
            self.promp = self._fit_demos(self.demos)
            self._write_model()

    @property
    def demos(self):
        """Every demonstration the ProMP is fitted to, as (stamps, positions): shipped, then learned."""
        return self._with_shipped(self.learned)

    def _with_shipped(self, learned):
        return self.shipped + [(s, p) for _, (_, s, p) in sorted(learned.items())]

    def known(self, ids):
        """True when a learned demonstration records one of ids."""
        ids = set(ids)
        return any(ids & set(rec[0]) for rec in self.learned.values())

    def check(self, stamps, positions):
        """(stamps, positions) as arrays; ValueError with the reason when the ProMP cannot learn them."""
        stamps, positions = np.asarray(stamps, float), np.asarray(positions, float)
        if positions.ndim != 2 or positions.shape[1] != len(self.lower) or stamps.shape != positions.shape[:1]:
            raise ValueError(f'joint demonstration must be (N, {len(self.lower)}) positions with N stamps, '
                             f'got {positions.shape} and {stamps.shape}')
        if not (np.all(np.isfinite(stamps)) and np.all(np.isfinite(positions))):
            raise ValueError('joint demonstration contains NaN or inf')
        outside = (positions < self.lower) | (positions > self.upper)
        if np.any(outside):
            k, j = np.argwhere(outside)[0]
            raise ValueError(f'outside the joint limits: joint {j} reaches {positions[k, j]:.3f} rad at sample '
                             f'{k} (limits {self.lower[j]:.3f} .. {self.upper[j]:.3f}); '
                             f'{int(np.sum(np.any(outside, axis=1)))} of {len(positions)} samples outside')
        return stamps, positions

    def learn(self, ids, stamps, positions):
        """Learn one demonstration recognised by ids; False when a learned one records one of ids or has the
        same stamps and positions (then it also records ids). ValueError when it cannot be learned; nothing
        is written then."""
        if not ids:
            raise ValueError('a demonstration needs an id')
        if self.known(ids):
            return False
        stamps, positions = self.check(stamps, positions)
        stem = self._demo_stem(stamps, positions)
        if stem in self.learned:
            ids = sorted(set(self.learned[stem][0]) | set(ids))
            self._write_demo(ids, stamps, positions)
            self.learned[stem] = (ids, stamps, positions)
            return False
        learned = dict(self.learned, **{stem: (list(ids), stamps, positions)})
        promp = self._fit_demos(self._with_shipped(learned))
        self._write_demo(ids, stamps, positions)
        self.learned, self.promp = learned, promp
        self._write_model()
        return True

    # ------------------------------------------------------------------ files
    def _fit_demos(self, demos):
        return ProMP(n_basis=self.n_basis, n_steps=self.n_steps, d=len(self.lower)).fit(demos)

    def _demo_stem(self, stamps, positions):
        return storage.content_id(stamps, positions).split(':')[-1][:32]

    def _write_demo(self, ids, stamps, positions):
        stem = self._demo_stem(stamps, positions)
        storage.atomic_write_json(os.path.join(self.directory, f'{stem}.json'),
                                  {'ids': list(ids), 'stamps': stamps, 'positions': positions})
        return stem

    def _write_model(self):
        storage.atomic_write_json(self.model_file, {'format': FORMAT, 'promp': self.promp.to_dict(),
                                                    'shipped': self.shipped_id, 'learned': sorted(self.learned)})

    def _read_model(self):
        if not os.path.isfile(self.model_file):
            return None

        def check(doc):
            if doc.get('format') != FORMAT:
                raise ValueError(f'format {doc.get("format")!r}, expected {FORMAT!r}')
            return doc, ProMP.from_dict(doc['promp'])
        read = storage.read_checked(self.model_file, check, self.warn)
        if read is None:
            return None
        doc, promp = read
        if doc.get('shipped') != self.shipped_id or doc.get('learned') != sorted(self.learned) or \
                (promp.n_basis, promp.n_steps) != (self.n_basis, self.n_steps):
            self.warn(f'{self.model_file} was fitted to other demonstrations or settings; fitting again to '
                      f'{len(self.demos)}')
            return None
        return promp

    def _read_learned(self):
        learned = {}
        if not os.path.isdir(self.directory):
            return learned
        for fname in sorted(os.listdir(self.directory)):
            if fname.startswith('.') or not fname.endswith('.json'):
                continue

            def check(doc):
                ids = [str(i) for i in doc['ids']]
                if not ids:
                    raise ValueError('no ids')
                return (ids,) + self.check(doc['stamps'], doc['positions'])
            rec = storage.read_checked(os.path.join(self.directory, fname), check, self.warn)
            if rec is not None:
                learned[self._demo_stem(*rec[1:])] = rec   # two files of the same data count once
        return learned

    def _migrate(self):
        """A model file of the earlier format holds every demonstration: the ones not shipped become
        demonstration files; True when it did (the model is then refitted)."""
        if not os.path.isfile(self.model_file):
            return False
        try:
            doc = storage.read_json(self.model_file)
            old = [(np.asarray(d['stamps'], float), np.asarray(d['positions'], float))
                   for d in doc['demonstrations']] if isinstance(doc, dict) and 'format' not in doc else []
        except storage.UNREADABLE + storage.INVALID:
            return False  # _read_model sets it aside
        shipped = {self._demo_stem(s, p) for s, p in self.shipped}
        for stamps, positions in old:
            if self._demo_stem(stamps, positions) in shipped:
                continue
            try:
                self.check(stamps, positions)
            except ValueError as exc:
                self.warn(f'demonstration of {self.model_file} not kept: {exc}')
                continue
            self._write_demo([storage.content_id(stamps, positions)], stamps, positions)
        return bool(old)

// The status panel (#status): one card `.robot[data-id=ID]` per UGV with its status, pose,
// speed, age of the last command, goal, and each link's set and measured values. Cards are
// built when the robot set changes and only their text is updated on each state message.

const STATUS_TEXT = {
  idle: 'idle',
  driving: 'driving',
  arrived: 'arrived',
  unreachable: 'unreachable',
  stopped: 'stopped',
  no_pose: 'no pose',
};

export class Panel {
  constructor(root, onSelect) {
    this.root = root;
    this.onSelect = onSelect;
    this.cards = new Map();
  }

  /** Build one card per robot id (in order), keeping nothing of the previous set. */
  setRobots(ids, colourOf) {
    this.root.replaceChildren();
    this.cards.clear();
    for (const id of ids) {
      const card = document.createElement('div');
      card.className = 'robot';
      card.dataset.id = id;
      card.innerHTML = `
        <div class="head">
          <i class="swatch"></i><span class="id"></span>
          <span class="status">&mdash;</span>
        </div>
        <dl class="kv">
          <dt>pose</dt><dd class="pose">&mdash;</dd>
          <dt>speed</dt><dd class="speed">&mdash;</dd>
          <dt>command age</dt><dd class="cmd-age">&mdash;</dd>
          <dt>goal</dt><dd class="goal">&mdash;</dd>
        </dl>
        <table class="linktab">
          <thead><tr><th></th><th>set delay</th><th>loss</th><th>measured</th><th>loss</th>
          </tr></thead>
          <tbody>
            <tr data-link="uplink"><th>up</th><td class="set"></td><td class="set-loss"></td>
              <td class="meas"></td><td class="meas-loss"></td></tr>
            <tr data-link="downlink"><th>down</th><td class="set"></td>
              <td class="set-loss"></td><td class="meas"></td><td class="meas-loss"></td></tr>
          </tbody>
        </table>`;
      card.querySelector('.id').textContent = id;
      card.querySelector('.swatch').style.background = colourOf(id);
      card.addEventListener('click', () => this.onSelect(id));
      this.root.append(card);
      this.cards.set(id, card);
    }
  }

  select(id) {
    for (const [rid, card] of this.cards) card.classList.toggle('selected', rid === id);
  }

  update(robots) {
    for (const [id, card] of this.cards) {
      const r = robots[id];
      if (!r) continue;
      const status = card.querySelector('.status');
      status.textContent = STATUS_TEXT[r.status] ?? String(r.status);
      status.className = `status s-${r.status}`;
      setText(card, '.pose', r.pose
        ? `${fix(r.pose[0], 2)}, ${fix(r.pose[1], 2)} m  ${fix(deg(r.pose[2]), 0)}\u00b0`
        : '\u2014');
      setText(card, '.speed', num(r.speed) ? `${fix(r.speed, 2)} m/s` : '\u2014');
      const age = card.querySelector('.cmd-age');
      age.textContent = num(r.command_age_s) ? `${fix(r.command_age_s, 2)} s` : '\u2014';
      age.classList.toggle('warn', r.status === 'driving' && r.command_age_s > 1.0);
      let goal = r.goal ? `${fix(r.goal[0], 2)}, ${fix(r.goal[1], 2)} m` : '\u2014';
      if (r.goal && r.reachable === false) goal += ' (unreachable)';
      setText(card, '.goal', goal);
      for (const link of ['uplink', 'downlink']) {
        const row = card.querySelector(`tr[data-link="${link}"]`);
        const l = r.links?.[link];
        if (!l) continue;
        const jitter = num(l.jitter) && l.jitter > 0 ? ` \u00b1${ms(l.jitter)}` : '';
        setText(row, '.set', num(l.delay) ? `${ms(l.delay)}${jitter} ms` : '\u2014');
        setText(row, '.set-loss', num(l.loss) ? pct(l.loss) : '\u2014');
        setText(row, '.meas', num(l.measured_delay_ms)
          ? `${fix(l.measured_delay_ms, 0)} ms` : '\u2014');
        setText(row, '.meas-loss', num(l.measured_loss) ? pct(l.measured_loss) : '\u2014');
      }
    }
  }
}

function setText(root, selector, text) {
  const el = root.querySelector(selector);
  if (el.textContent !== text) el.textContent = text;
}

function num(x) {
  return typeof x === 'number' && Number.isFinite(x);
}

function fix(x, digits) {
  return Number(x).toFixed(digits);
}

function deg(rad) {
  return (rad * 180) / Math.PI;
}

function ms(s) {
  return fix(s * 1000, 0);
}

function pct(p) {
  return `${fix(p * 100, p < 0.1 ? 1 : 0)} %`;
}
